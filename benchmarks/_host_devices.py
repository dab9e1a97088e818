"""``--devices N`` (or ``--devices=N``, or several counts ``--devices 2 4``) for the benchmarks:
that many forced host devices (the largest count given), one per core by default.

Imported before jax, because XLA reads ``XLA_FLAGS`` when it starts.
"""

import argparse
import os
import sys

_pre = argparse.ArgumentParser(add_help=False)
_pre.add_argument("--devices", type=int, nargs="+", default=[1])
DEVICES = max(_pre.parse_known_args(sys.argv[1:])[0].devices)
if DEVICES > 1:
    os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count={DEVICES}"
