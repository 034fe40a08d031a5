# Dask settings for a cluster that plans fm2plan teams (CPU-bound tasks). Copy this file into
# ~/.config/dask/ (or point DASK_CONFIG at this folder) on the scheduler's, the workers' and
# the client's machines. Each figure was measured on 2 cores (README, "Several teams");
# benchmarks/bench_teams.py starts its cluster with these.
distributed:
  worker:
    profile:
      enabled: false            # the statistical profiler samples every thread each 10 ms: ~15 %
    memory:
      monitor-interval: 1s      # default 100ms
  nanny:
    pre-spawn-environ:
      # set at all, it turns off glibc's sliding mmap threshold: each mid-size temporary becomes
      # a fresh mmap, and a team plans 15-30 % slower than in a forked process
      MALLOC_TRIM_THRESHOLD_: null
  admin:
    tick:
      interval: 1s              # default 20ms: with the monitors, 6 % of a core beside the plans
    system-monitor:
      interval: 2s              # default 500ms
  client:
    direct-to-workers: true     # where the client can reach the workers: one hop, not two
