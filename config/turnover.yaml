# Written by workflow/scripts/turnover.py: per-case t_end (s) so that the steady window
# holds at least one turnover of the hopper's grains. Rerun the script as cases are
# analysed; the workflow reads this file (config key t_end_file).
# a45_D6R: the orifice clogged for 4.10 s of the window, so W = 8.0 grains/s is not a flowing rate; keeps t_end 5.5
# a45_D8R: W = 310.9 grains/s, 19994 grains in the hopper: 2 turnovers needs t_end >= 129.62 s -> 130 s (turnover: N in the config)
# a45_D12R: W = 1218.4 grains/s, 19981 grains in the hopper: 1 turnover needs t_end >= 17.40 s -> 17.5 s
# a45_D16R: W = 2864.9 grains/s, 19962 grains in the hopper: 1 turnover needs t_end >= 7.97 s -> 8 s
# a45_D24R: W = 8916.0 grains/s, 19902 grains in the hopper: 1 turnover needs t_end >= 3.23 s -> 5.5 s
# a60_D6R: the orifice clogged for 0.24 s of the window, so W = 142.9 grains/s is not a flowing rate; keeps t_end 5.5
# a60_D8R: W = 425.2 grains/s, 19992 grains in the hopper: 1 turnover needs t_end >= 48.02 s -> 48.5 s
# a60_D12R: W = 1555.1 grains/s, 19979 grains in the hopper: 1 turnover needs t_end >= 13.85 s -> 14 s
# a60_D16R: W = 3563.7 grains/s, 19958 grains in the hopper: 1 turnover needs t_end >= 6.60 s -> 7 s
# a60_D24R: W = 10750.7 grains/s, 19897 grains in the hopper: 1 turnover needs t_end >= 2.85 s -> 5.5 s
# a75_D6R: W = 265.8 grains/s: 1 turnover needs t_end >= 76.23 s, beyond --max-t-end 70 s; keeps t_end 5.5
# a75_D8R: W = 634.6 grains/s, 19991 grains in the hopper: 1 turnover needs t_end >= 32.50 s -> 32.5 s
# a75_D12R: W = 2120.6 grains/s, 19976 grains in the hopper: 1 turnover needs t_end >= 10.42 s -> 10.5 s
# a75_D16R: W = 4749.3 grains/s, 19956 grains in the hopper: 1 turnover needs t_end >= 5.20 s -> 5.5 s
# a75_D24R: W = 13997.3 grains/s, 19891 grains in the hopper: 1 turnover needs t_end >= 2.42 s -> 5.5 s
# a60_D8R_paper: turnover: false in the config; keeps t_end 5.5
# a60_D8R_reinsert_top: turnover: false in the config; keeps t_end 5.5
# a60_D8R_wall_E: turnover: false in the config; keeps t_end 5.5
# a60_D8R_wall_mu_half: turnover: false in the config; keeps t_end 5.5
# a60_D8R_fill_4R: turnover: false in the config; keeps t_end 5.5
# a45_D6R_seed2: turnover: false in the config; keeps t_end 5.5
t_end:
  a45_D12R: 17.5
  a45_D16R: 8.0
  a45_D24R: 5.5
  a45_D8R: 130.0
  a60_D12R: 14.0
  a60_D16R: 7.0
  a60_D24R: 5.5
  a60_D8R: 48.5
  a75_D12R: 10.5
  a75_D16R: 5.5
  a75_D24R: 5.5
  a75_D8R: 32.5
