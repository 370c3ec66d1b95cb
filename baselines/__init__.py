"""CNN confidence baselines (CCNN, LGC-Net, OTB): PyTorch definitions, training on the
non-evaluation frames of ../shared/data, ONNX export, and the official-CCNN converter.

An optional extra (needs torch; the converter needs tensorflow in its own venv);
confbench's runtime never imports it. See baselines/README.md.
"""
