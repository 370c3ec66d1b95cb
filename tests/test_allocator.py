"""The allocator policy (confbench.allocator): freed large blocks reused under "reuse" (counted
as page faults of a fresh process, not timed), what the run records, refusals."""
import json
import platform
import subprocess
import sys

import pytest

from confbench import allocator
from confbench.errors import ConfigError

_FAULTS = """
import json, resource, sys
import numpy as np
from confbench import allocator
rec = allocator.apply(sys.argv[1])
faults = []
for _ in range(3):  # a frame's 256 MB volume, written, freed, and the next frame's
    f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    a = np.empty(256 << 20, np.uint8)
    a[::4096] = 1
    faults.append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0)
    del a
print(json.dumps({"record": rec, "faults": faults}))
"""


def _faults(policy):
    out = subprocess.run([sys.executable, "-c", _FAULTS, policy], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="the reuse policy acts on glibc's malloc only")
def test_reuse_keeps_freed_blocks_for_the_next_frame():
    """Under "system" every 256 MB block is fresh pages again (>= 128 faults even with 2 MB huge
    pages); under "reuse" the second and third blocks are the first one's pages (no faults)."""
    system, reuse = _faults("system"), _faults("reuse")
    assert system["record"] == {"policy": "system", "allocator": f"glibc {platform.libc_ver()[1]}"}
    assert reuse["record"]["policy"] == "reuse"
    assert reuse["record"]["mmap_threshold_bytes"] == allocator.MMAP_THRESHOLD >= 256 << 20
    assert min(system["faults"][1:]) >= 128, system
    assert max(reuse["faults"][1:]) < 16, reuse


def test_without_glibc_the_record_says_nothing_changed(monkeypatch):
    monkeypatch.setattr(platform, "libc_ver", lambda: ("", ""))
    rec = allocator.record("reuse")
    assert rec["policy"] == "system" and rec["requested"] == "reuse" and "not glibc" in rec["note"]
    assert allocator.record("system") == {"policy": "system", "allocator": rec["allocator"]}


def test_unknown_policy_is_a_one_line_error():
    with pytest.raises(ConfigError, match=r"--allocator 'keep' is not one of reuse, system") as e:
        allocator.check_policy("keep")
    assert "\n" not in str(e.value)
    from confbench.executors import make_executor

    with pytest.raises(ConfigError, match="--allocator"):
        make_executor("processes", workers=2, allocator="keep")
