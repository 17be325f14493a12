# Monte Carlo over the seed paper's soil (Table 1): k_c, k_phi and n each drawn uniformly within +-20 % of
# their Table 1 values (7075 N/m^(n+1), 29850 N/m^(n+2), 0.83), independently, seeded. The other soil
# parameters stay at the documented defaults (cohesion 170 Pa, K 17.8 mm, phi 38 deg). Studied: how much
# the climbing speed, slip and sinkage of the paper rover (both wheels Bekker, 50 kg on the single track,
# lunar gravity) vary with these three uncertain parameters on the paper's 20 deg slope, over the steady
# window (the last quarter of a 15 s run that starts at the foot of the slope:
# examples/sweeps/bases/traversability_rover.yaml).
#
# Run: cosim sweep examples/sweeps/soil_monte_carlo.yaml --out results/sweeps/soil_monte_carlo --workers 2
# Cost: 20 cases of about 0.15 cpu/sim (both wheels Bekker): 25 s of sweep, 36 s for the whole command,
# with the default 2 workers on 2 shared cores (Intel Xeon @ 2.0 GHz, load ~1.5).
base: bases/traversability_rover.yaml
monte_carlo:
  samples: 20
  seed: 13
  parameters:
    terrain.soil.k_c_N_per_m_n1: {distribution: relative_uniform, nominal: 7075.0, spread: 0.2}
    terrain.soil.k_phi_N_per_m_n2: {distribution: relative_uniform, nominal: 29850.0, spread: 0.2}
    terrain.soil.n: {distribution: relative_uniform, nominal: 0.83, spread: 0.2}
time_limit_s: 600
