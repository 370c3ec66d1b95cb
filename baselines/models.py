"""The CNN baselines' torch definitions now live in :mod:`confbench.training.models` (one
implementation, used by ``confbench train`` and the scripts here); re-exported for the scripts."""
from confbench.training.models import CCNN, LGC, OTB, ConfNet, LGCFusion, build  # noqa: F401
