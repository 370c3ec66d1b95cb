"""The TOML reader of this Python: the standard library's ``tomllib`` (3.11+), else ``tomli``
(the same API; a dependency of confbench on Python < 3.11)."""
try:
    import tomllib
except ModuleNotFoundError:  # Python < 3.11
    import tomli as tomllib

__all__ = ["tomllib"]
