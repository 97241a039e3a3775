# A small made-up hybrid in FASTSim 3's vehicle layout (only the fields the importer reads), for tests that
# need no fastsim package. Written for this project; not FASTSim data.
name: Test Hybrid
min_fastsim_version: 3.1.0
pt_type:
  HEV:
    res:
      thrml: None
      pwr_out_max_watts: 40000.0
      energy_capacity_joules: 3600000.0
      eff_interp:
        Constant: 0.98
      min_soc: 0.3
      max_soc: 0.9
    fs:
      energy_capacity_joules: 1.0e9
    fc:
      thrml: None
      pwr_out_max_watts: 60000.0
      eff_interp_from_pwr_out:
        data:
          grid: [[0.0, 0.05, 0.1, 0.2, 0.4, 0.6, 1.0]]
          values: [0.1, 0.25, 0.33, 0.37, 0.36, 0.34, 0.31]
        strategy: Linear
        extrapolate: Error
      pwr_idle_fuel_watts: 2000.0
    em:
      eff_interp_achieved:
        data:
          grid: [[0.0, 0.1, 0.4, 1.0]]
          values: [0.85, 0.9, 0.94, 0.92]
        strategy: Linear
        extrapolate: Error
      pwr_out_max_watts: 50000.0
    transmission:
      eff_interp: 0.97
    pt_cntrl:
      RGWDB:
        fc_min_time_on_seconds: 8.0
chassis:
  drag_coef: 0.3
  frontal_area_square_meters: 2.2
  wheel_rr_coef: 0.008
  wheel_inertia_kilogram_square_meters: 0.8
  num_wheels: 4
  wheel_radius_meters: 0.32
  wheel_fric_coef: 0.8
  drive_axle_weight_frac: 0.6
cabin: None
hvac: None
mass_kilograms: 1500.0
pwr_aux_base_watts: 700.0
