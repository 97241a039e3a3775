"""Reference energy management on a known speed trace: driving a trace, thermostat and ECMS rules, DP."""
