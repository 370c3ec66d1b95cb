"""The DDCV paper's published Tables II and III (from ../shared/docs/paper.md).

These numbers were computed by the paper's authors on data and weights that
confbench does not have. They are only ever shown beside computed numbers and
always labelled "paper" — never as confbench's own results.
"""
PAPER_CITATION = ("C.-W. Liu et al., Integrating Disparity Confidence Estimation into Relative Depth "
                  "Prior-Guided Unsupervised Stereo Matching, IEEE TCSVT")

TABLE2_METHODS = ["CCNN", "LGC", "OTB", "SEDNet", "DDCV"]
#: (dataset, input network) -> (input EPE, {method: AUC x100}, optimal)
TABLE2 = {
    ("KITTI", "SEDNet"): (1.16, dict(CCNN=72.5, LGC=67.6, OTB=73.1, SEDNet=66.9, DDCV=62.1), 26.4),
    ("KITTI", "Un-ViTAStereo"): (1.02, dict(CCNN=64.2, LGC=58.4, OTB=74.0, SEDNet=55.9, DDCV=54.4), 25.1),
    ("KITTI", "IGEV-Stereo"): (1.01, dict(CCNN=75.0, LGC=70.3, OTB=79.5, SEDNet=66.8, DDCV=69.0), 30.1),
    ("KITTI", "CREStereo"): (0.92, dict(CCNN=56.2, LGC=59.2, OTB=64.5, SEDNet=45.9, DDCV=51.2), 22.4),
    ("Middlebury", "SEDNet"): (2.24, dict(CCNN=111, LGC=99.5, OTB=115, SEDNet=52.1, DDCV=70.8), 27.2),
    ("Middlebury", "Un-ViTAStereo"): (1.96, dict(CCNN=114, LGC=103, OTB=113, SEDNet=81.9, DDCV=75.4), 30.1),
    ("Middlebury", "IGEV-Stereo"): (1.01, dict(CCNN=76.9, LGC=65.3, OTB=70.1, SEDNet=44.6, DDCV=46.1), 16.7),
    ("Middlebury", "CREStereo"): (0.64, dict(CCNN=37.1, LGC=31.9, OTB=35.7, SEDNet=27.8, DDCV=26.5), 9.51),
    ("ETH3D", "SEDNet"): (0.78, dict(CCNN=37.3, LGC=37.1, OTB=36.8, SEDNet=37.6, DDCV=36.7), 13.8),
    ("ETH3D", "Un-ViTAStereo"): (0.36, dict(CCNN=27.8, LGC=25.7, OTB=24.9, SEDNet=17.9, DDCV=21.7), 9.13),
    ("ETH3D", "IGEV-Stereo"): (0.09, dict(CCNN=8.38, LGC=7.50, OTB=7.92, SEDNet=5.89, DDCV=7.49), 2.72),
    ("ETH3D", "CREStereo"): (0.21, dict(CCNN=15.8, LGC=15.0, OTB=14.2, SEDNet=12.0, DDCV=13.9), 5.68),
}
#: Table III, ms per megapixel on an RTX 4090
TABLE3 = {"CCNN": 47.2, "OTB": 678, "SEDNet": 6.42, "DDCV": 9.13}
TABLE3_DEVICE = "NVIDIA RTX 4090 (paper)"

#: confbench method name -> paper column
METHOD_TO_PAPER = {"ccnn": "CCNN", "lgc": "LGC", "otb": "OTB", "sednet": "SEDNet", "sednet-head": "SEDNet",
                   "ddcv": "DDCV"}


def paper_dataset(label: str):
    """Map a dataset label to the paper's dataset family (KITTI / Middlebury / ETH3D) or None."""
    l = label.lower()
    if "kitti" in l:
        return "KITTI"
    if "midd" in l:
        return "Middlebury"
    if "eth3d" in l:
        return "ETH3D"
    return None


def paper_input(label: str):
    l = label.lower().replace("_", "-")
    for key, name in (("sednet", "SEDNet"), ("vita", "Un-ViTAStereo"), ("igev", "IGEV-Stereo"),
                      ("crestereo", "CREStereo")):
        if key in l:
            return name
    return None
