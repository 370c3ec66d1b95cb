"""Run a module-level evaluation script UNMODIFIED and write the values it computed at full
precision (the script prints only a few decimals; its globals keep the float64 values).

    python capture.py OUT.json NAMES --path SCRIPT.py [ARGS ...]      # runpy.run_path(SCRIPT)
    python capture.py OUT.json NAMES --module PKG.MOD [ARGS ...]      # runpy.run_module(PKG.MOD)

NAMES is a comma-separated list of the script's global names to keep (floats, or lists of floats);
``sys.argv`` is set to the script and ARGS as if it had been run from the shell, in the current
directory. The script's stdout is passed through unchanged (the golden ``*.txt`` files keep it).
Numbers are written with ``repr`` (shortest round-trip form: the exact float64).
"""
import json
import runpy
import sys


def _plain(v):
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    return float(v)


def main(argv):
    out, names, how, target, *args = argv
    sys.argv = [target, *args]
    if how == "--path":
        g = runpy.run_path(target, run_name="__main__")
    elif how == "--module":
        g = runpy.run_module(target, run_name="__main__", alter_sys=True)
    else:
        raise SystemExit(f"capture.py: expected --path or --module, got {how!r}")
    sys.stdout.flush()
    values = {n: _plain(g[n]) for n in names.split(",")}
    with open(out, "w") as f:
        json.dump(values, f, indent=1)
        f.write("\n")


if __name__ == "__main__":
    main(sys.argv[1:])
