"""Sum a compile log (``JAXSPH_COMPILE_LOG=DIR pytest ...``, tests/conftest.py):
compilation seconds and counts per test, largest first, and the suite's total.

    python tests/compile_log.py DIR [N]
"""

import collections
import json
import pathlib
import sys


def main(argv):
    d = pathlib.Path(argv[0])
    top = int(argv[1]) if len(argv) > 1 else 30
    comp = collections.defaultdict(lambda: [0.0, 0])
    hits = collections.Counter()
    for f in sorted(d.glob("*.jsonl")):
        for line in f.read_text().splitlines():
            r = json.loads(line)
            if r["event"] == "backend_compile_duration":
                comp[r["test"]][0] += r["s"]
                comp[r["test"]][1] += 1
            else:
                hits[r["test"]] += 1
    total = sum(v[0] for v in comp.values())
    print(f"{sum(v[1] for v in comp.values())} compilations, {total:.0f} s; {sum(hits.values())} cache loads")
    for test, (s, n) in sorted(comp.items(), key=lambda kv: -kv[1][0])[:top]:
        print(f"{s:8.1f} s {n:5d}  {test}")


if __name__ == "__main__":
    main(sys.argv[1:])
