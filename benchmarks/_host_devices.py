"""``--devices N`` (or ``--devices=N``) for the benchmarks: N forced host devices, one per core.

Imported before jax, because XLA reads ``XLA_FLAGS`` when it starts.
"""

import argparse
import os
import sys

_pre = argparse.ArgumentParser(add_help=False)
_pre.add_argument("--devices", type=int, default=1)
DEVICES = _pre.parse_known_args(sys.argv[1:])[0].devices
if DEVICES > 1:
    os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count={DEVICES}"
