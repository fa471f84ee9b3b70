"""The Python keyword of every scenario key (`driftfleet scenario show` prints them all).

A keyword is the key's own name, except where two tables share a name (`mode`, `speed`)
or the name would say less than its table (`strategy.name` is `strategy=`). A whole table
can also be given as a dict: ``Scenario(fleet={"drifters": 3})``.
"""

KEYWORDS = {
    "seed": "seed",
    "field": "field",
    # [fleet]
    "asvs": "fleet.asvs",
    "asv_speed_mps": "fleet.asv_speed_mps",
    "asv_time": "fleet.asv_time",
    "drifters": "fleet.drifters",
    "drifter_life": "fleet.drifter_life",
    "deploy_time": "fleet.deploy_time",
    "diffusivity_m2ps": "fleet.diffusivity_m2ps",
    "asv_noise_mps": "fleet.asv_noise_mps",
    "gps_noise_m": "fleet.gps_noise_m",
    "slip_factor": "fleet.slip_factor",
    "slip_velocity_mps": "fleet.slip_velocity_mps",
    "fix_period": "fleet.fix_period",
    "external_drifters": "fleet.external_drifters",
    "asv": "fleet.asv",
    # [strategy]
    "strategy": "strategy.name",
    "planner": "strategy.planner",
    "gamma": "strategy.gamma",
    "f_n": "strategy.f_n",
    "b_n": "strategy.b_n",
    "n_f": "strategy.n_f",
    "seed_radius_m": "strategy.seed_radius_m",
    # [estimate]
    "kernel_variance": "estimate.kernel_variance",
    "length_scale_cells": "estimate.length_scale_cells",
    "prior_mean": "estimate.prior_mean",
    "kernel": "estimate.kernel",
    "estimate_mode": "estimate.mode",
    "omega_l": "estimate.omega_l",
    "pad_l": "estimate.pad_l",
    "path_min_l": "estimate.path_min_l",
    "noise_floor_mps": "estimate.noise_floor_mps",
    "sample_window": "estimate.sample_window",
    "assumed_diffusivity_m2ps": "estimate.assumed_diffusivity_m2ps",
    "assumed_gps_noise_m": "estimate.assumed_gps_noise_m",
    "assumed_asv_noise_mps": "estimate.assumed_asv_noise_mps",
    # [comms]
    "links": "comms.links",
    "shore": "comms.shore",
    "store_and_forward": "comms.store_and_forward",
    "vehicle_links": "comms.vehicle_links",
    "planning": "comms.planning",
    "silence": "comms.silence",
    # [clock]
    "clock_mode": "clock.mode",
    "clock_speed": "clock.speed",
    "clock_run": "clock.run",
    "lost_after": "clock.lost_after",
    # [outputs]
    "out_dir": "outputs.dir",
}

#: Tables a dict may set whole.
TABLES = ("fleet", "strategy", "estimate", "comms", "clock", "outputs", "frame", "import")
