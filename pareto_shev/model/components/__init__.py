"""The powertrain's components: road load, motor, genset and fuel map, battery, engine rule, tables."""
