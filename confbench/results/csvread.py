"""Read a results CSV (per_frame.csv, summary.csv) with every float parsed exactly.

The CSVs hold each float in 17 significant digits, which name one double. pandas before 3.1
parses them with a converter that is not correctly rounded (pandas 1.5: 29 % of random 17-digit
values come back one unit in the last place off) unless ``float_precision="round_trip"`` is
asked for; from 3.1 the default converter is exact and that argument is deprecated."""
from __future__ import annotations


def read_results_csv(path):
    """The table at ``path`` (empty cells NaN, "NA" and the like kept as text), floats exact."""
    import pandas as pd

    exact = {} if tuple(int(p) for p in pd.__version__.split(".")[:2]) >= (3, 1) else {"float_precision": "round_trip"}
    return pd.read_csv(path, keep_default_na=False, na_values=[""], **exact)
