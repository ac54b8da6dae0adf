"""pandas' side of `cargo bench -p specula-demo --bench parse_vs_pandas`.

A resident server: each line on stdin is a path; it answers with one line, the
seconds `pandas.read_csv(path, comment="#")` took (time.perf_counter around the
call only) and the row count. The first line it prints is pandas' version.
Exit status 3 if pandas is missing.
"""

import sys
import time

try:
    import pandas as pd
except ImportError:
    sys.exit(3)

print(f"pandas {pd.__version__}", flush=True)
for line in sys.stdin:
    path = line.strip()
    if not path:
        break
    t0 = time.perf_counter()
    df = pd.read_csv(path, comment="#")
    dt = time.perf_counter() - t0
    print(f"{dt!r} {len(df)}", flush=True)
    del df
