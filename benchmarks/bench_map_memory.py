"""CPU time and peak RSS of build_map on one scenario file, in this process.

Run it once per tree, one after the other (a fresh process each, so that the peak RSS is
the map's): ``PYTHONPATH=/work/wt/base python benchmarks/bench_map_memory.py FILE`` and
``PYTHONPATH=. python benchmarks/bench_map_memory.py FILE``; it prints which optuav it used.
The 5 000-threat file is made by ``bench_map_guard.py``'s generator (seed 2).
"""

import resource
import sys
import time
import warnings

import optuav
from optuav import build_map, load_scenario

warnings.simplefilter("ignore")
s = load_scenario(sys.argv[1])
t = time.process_time()
tm = build_map(s)
r = resource.getrusage(resource.RUSAGE_SELF)
print(f"{optuav.__file__}: {len(s.threats)} threats -> {tm.n_nodes} nodes; build_map CPU {time.process_time() - t:.2f} s; "
      f"peak RSS {r.ru_maxrss / 1024:.0f} MB", flush=True)
