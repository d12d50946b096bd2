# Parameters of the bus room (forkpilot.bus.config.BusConfig validates them; errors name the key).
zenoh:
  listen_host: 127.0.0.1          # a session listens on tcp/<listen_host>:<free port> unless told otherwise
  reliable: true                  # reliable transport for every publisher
  block_when_congested: true      # a slow subscriber slows the publisher instead of losing messages
  malloc_mmap_threshold_bytes: 33554432   # node processes keep freed buffers below 32 MiB in the heap
  malloc_trim_threshold_bytes: 268435456  # ... and return heap to the OS only above 256 MiB free
recorder:
  chunk_size_bytes: 262144        # a killed process loses at most the chunk being filled
  compression: zstd               # zstd | lz4 | none
  foxglove: true                  # also write the Foxglove visualisation channels
replay:
  abs_tol: 1.0e-9                 # default absolute tolerance of float fields and arrays
  rel_tol: 1.0e-9                 # relative tolerance on top of it
  max_reported: 20                # mismatches listed in a report (all are counted)
ping:
  roundtrip_timeout_s: 2.0        # an echo later than this counts as lost
  ready_timeout_s: 10.0           # time for the echo process's routes to come up
  burst_timeout_s: 60.0           # time for every echo of a burst to arrive
  startup_timeout_s: 20.0         # time for the echo process to print "ready"
