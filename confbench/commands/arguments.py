"""The command-line arguments of the subcommands with many of them (run, prior-sweep, predict, table,
models); ``confbench/cli.py`` assembles the parser and holds the handlers. Every flag has a help
line that states its default (tests/test_cli_help.py walks them all)."""
from __future__ import annotations

import argparse


def add_run_args(p: argparse.ArgumentParser, sweep: bool = False) -> None:
    """Arguments of ``confbench run`` (and ``prior-sweep``: ``sweep=True``)."""
    _what_args(p, sweep)
    _protocol_args(p)
    _execution_args(p)


def _what_args(p: argparse.ArgumentParser, sweep: bool) -> None:
    g = p.add_argument_group("what to evaluate")
    g.add_argument("--config", help="TOML run configuration; --frames/--limit/--split/--reldepth/--param/--protocol "
                                    "flags override it (and say so), --dataset/--root/--inputs/--pred are refused")
    g.add_argument("--dataset", default=None, help="dataset name(s), comma-separated (default: sample); "
                                                   "'kitti' / 'middlebury' detect the year from the layout")
    g.add_argument("--root", default=None, help="dataset root folder (one dataset)")
    g.add_argument("--split", default=None, help="dataset split (e.g. training, Q, H)")
    g.add_argument("--frames", default=None, help="comma-separated frame ids to evaluate")
    g.add_argument("--limit", type=int, default=None, help="evaluate only the first N frames")
    g.add_argument("--inputs", default=None, help="built-in input disparity sources, comma-separated, or 'none' "
                                                  "(default: sgbm,bm; none when --pred is given)")
    g.add_argument("--pred", action="append", default=[],
                   metavar="NAME=DIR[:fmt=F][:scale=S][:invalid=V][:negate][:pattern=P][:crop=C]",
                   help="a folder of predicted disparities to evaluate as input NAME (repeatable); options after "
                        "the folder apply to this input only: fmt (auto, pfm, kitti, png, npy), scale, invalid "
                        "(raw value meaning no disparity), negate, pattern (file name per frame with the "
                        "placeholders {id} = frame id, {scene} = its last part, {res} = MiddEval3 resolution, "
                        "{dataset} = the adapter name, "
                        "e.g. pattern={id}_pred.png), crop (undo a network's padding: auto, top-right, split, "
                        "split-bottom, bottom-right); docs/data.md")
    g.add_argument("--pred-right", action="append", default=[], metavar="NAME=DIR",
                   help="right-view disparities of input NAME (so left-right measures such as lrc run on it)")
    g.add_argument("--pred-format", default=None, help="format of every --pred: auto, pfm, kitti, png, npy")
    g.add_argument("--pred-scale", type=float, default=None, help="value per pixel of disparity for --pred-format png")
    g.add_argument("--pred-invalid", type=float, default=None, help="raw value marking invalid pixels in --pred files")
    g.add_argument("--negate", action="store_true", help="--pred maps store negative disparity (RAFT-style)")
    g.add_argument("--allow-training-frames", action="store_true",
                   help="score a model from `confbench train` on the frames it was trained on (refused otherwise; said)")
    g.add_argument("--skip-training-frames", action="store_true", help="or leave those frames out of the run (said)")
    if not sweep:
        g.add_argument("--methods", default=None,
                       help="confidence methods, comma-separated; family:F adds a family's methods (e.g. "
                            "family:hand-crafted; families: `confbench methods`); auto or default: every method "
                            "whose inputs are available")
        g.add_argument("--param", action="append", default=[], metavar="METHOD.KEY=VALUE",
                       help="set a method parameter, e.g. ddcv.sigma=3 (repeatable; checked before any work)")
        g.add_argument("--bind", action="append", default=[], metavar="METHOD=INPUT",
                       help="the input network a precomputed confidence (sednet, precomputed) belongs to; "
                            "METHOD=* scores it against every input")
        g.add_argument("--reldepth", default=None,
                       help="relative-depth prior: auto (default) | simulated | none | files:DIR | onnx:MODEL | tflite:MODEL | a models-registry name")
    g.add_argument("--reldepth-orientation", default=None, choices=["closer", "farther"],
                   help="for files:/onnx:/tflite: priors: larger = closer (inverse depth) or larger = farther "
                        "(depth); default: the model's registered convention (PyDNet++: farther), files: closer")
    g.add_argument("--skip-missing", action="store_true", help="evaluate complete frames only, counting and reporting the rest")
    g.add_argument("--no-sanity-check", action="store_true",
                   help="accept input disparities whose scale disagrees with the GT (recorded in run.json and tables)")
    g.add_argument("--keep-going", action="store_true",
                   help="exit 0 although some method failed on some frame (failures listed in the table footer)")


def _protocol_args(p: argparse.ArgumentParser) -> None:
    pr = p.add_argument_group("protocol")
    pr.add_argument("--protocol", default=None, help="preset: default, sednet, poggi, laf")
    pr.add_argument("--pooling", choices=["pooled", "per-image"], default=None,
                    help="pooled: one curve over all pixels of a dataset; per-image: the mean of per-frame AUCs "
                         "(default: the protocol's)")
    pr.add_argument("--ties", choices=["exact", "sort", "numpy-argsort"], default=None,
                    help="tied confidences: exact = expected value over tie orders, sort = pixel order, "
                         "numpy-argsort = SEDNet's script's order (default: the protocol's; sednet: numpy-argsort)")
    pr.add_argument("--mask", choices=["all", "noc"], default=None,
                    help="evaluated GT pixels: all, or non-occluded only where the dataset has the mask "
                         "(default: all)")
    pr.add_argument("--max-disp", type=float, default=None,
                    help="evaluate only GT disparities below this (px; default: the protocol's, none for default)")
    pr.add_argument("--holes", choices=["intersect", "fill", "zero"], default=None,
                    help="input holes: intersect = evaluate where the input is valid (coverage reported), fill = "
                         "KITTI devkit fill, zero = a hole is 0 px (default: the protocol's; intersect for default)")
    pr.add_argument("--metric", default=None,
                    help="error criteria, comma-separated: epe, bad<tau> (bad3, bad0.5), d1; the first is the "
                         "primary one (auc column), the others add auc_<name> columns, e.g. epe,bad3,d1")
    pr.add_argument("--density-steps", type=int, default=None,
                    help="density points 0, 1/N, ..., 1 of the ROC curve (default: the protocol's, 20)")


def _execution_args(p: argparse.ArgumentParser) -> None:
    from ..allocator import POLICIES

    ex = p.add_argument_group("execution")
    ex.add_argument("--out", default=None, help="results folder (default: confbench-runs/<datasets>-<config hash>)")
    ex.add_argument("--force", action="store_true", help="recompute every result even where a stored one is current")
    ex.add_argument("--executor", choices=["serial", "processes", "dask"], default="serial",
                    help="where tasks run: this process, a local process pool, or a Dask cluster (default: serial)")
    ex.add_argument("--workers", type=int, default=None, help="workers for --executor processes/dask (setting it alone implies processes)")
    ex.add_argument("--threads-per-worker", type=int, default=1,
                    help="threads each worker's numeric libraries use (numba, onnxruntime, OpenCV; default 1)")
    ex.add_argument("--scheduler", default=None, help="Dask scheduler address, e.g. tcp://HOST:8786")
    ex.add_argument("--allocator", choices=POLICIES, default="reuse",
                    help="reuse (default): the computing processes keep freed large blocks for the next frame "
                         "(glibc; no fresh pages per frame, the process keeps its peak memory); system: the C "
                         "allocator's defaults. Results are identical; recorded in run.json")
    ex.add_argument("--repeats", type=int, default=None, help="timed repeats per method and frame (default 1)")
    ex.add_argument("--warmup", type=int, default=None,
                    help="untimed warm-up calls per (process, method, frame size) before the timed ones (default 1)")
    ex.add_argument("--no-timing-isolation", action="store_true",
                    help="let timed calls overlap other tasks (faster with --workers; Table III then says its "
                         "times are not isolated). Default: no method is timed while another task computes")
    ex.add_argument("--save-confidence", default=None, metavar="DIR[:fmt=pfm|npy|png16]",
                    help="write every method's confidence map of every frame under DIR/<dataset>/<input>/<method>/"
                         "<frame_id>.<ext> (higher = more confident; pfm/npy exact, png16 per-frame min-max as AUC.py reads "
                         "confidence PNGs: per-image protocols only) with "
                         "DIR/manifest.json; readable back by the precomputed method (default: not written)")
    ex.add_argument("--cache-dir", default=None, help="where computed inputs/priors are cached (default: <out>/cache)")
    ex.add_argument("--no-plots", action="store_true", help="do not draw the ROC figure (plots/roc.png, .pdf)")
    ex.add_argument("--compare-paper", action="store_true", help="print the paper's published figures beside the tables")
    ex.add_argument("--quiet", action="store_true", help="no progress bar")


def add_predict_args(parser) -> None:
    """Arguments of ``confbench predict``."""
    from ..inputs.onnx_stereo import NORMALIZATIONS, OUT_FORMATS, PRESETS

    parser.add_argument("--onnx", required=True, help="the ONNX stereo network (left/right images in, disparity out)")
    parser.add_argument("--dataset", required=True, help="dataset adapter name (see `confbench datasets`)")
    parser.add_argument("--root", default=None, help="dataset root folder")
    parser.add_argument("--split", default=None, help="dataset split, e.g. training, Q, H (default: the adapter's)")
    parser.add_argument("--out", required=True, help="output folder: <out>/<frame_id>.<fmt>")
    parser.add_argument("--preset", choices=sorted(PRESETS), default="generic",
                        help="the network family's input conventions (normalisation, padding, output; default generic)")
    parser.add_argument("--input-size", default=None, help="HxW the network is fed (dynamic models), e.g. 480x640")
    parser.add_argument("--pad-multiple", type=int, default=None,
                        help="pad the images to a multiple of this (the output is cropped back; default: the preset's)")
    parser.add_argument("--fit", choices=["pad", "resize"], default=None,
                        help="fixed-size models: pad when the image fits, or always resize")
    parser.add_argument("--normalize", choices=NORMALIZATIONS, default=None,
                        help="input normalisation (default: the preset's)")
    parser.add_argument("--channel-order", choices=["rgb", "bgr"], default=None,
                        help="channel order the network expects (default: the preset's)")
    parser.add_argument("--output-channel", type=int, default=None,
                        help="which output of the network is the disparity (default: the preset's, 0)")
    parser.add_argument("--output-scale", type=float, default=None, help="multiply the raw output (-1: RAFT-style)")
    parser.add_argument("--init-model", default=None, help="CREStereo: the no-flow model for the half-size pass")
    parser.add_argument("--format", dest="fmt", choices=sorted(OUT_FORMATS), default="pfm",
                        help="output file format of the flat layout (default pfm)")
    parser.add_argument("--layout", choices=["flat", "kitti", "middlebury"], default="flat",
                        help="flat: <out>/<frame_id>.<fmt>; kitti: the submission's <out>/disp_0/<frame_id>.png "
                             "(uint16 x 256); middlebury: MiddEval3's <out>/training<res>/<Scene>/disp0<NAME>.pfm "
                             "with time<NAME>.txt (default flat)")
    parser.add_argument("--result-name", default="CB",
                        help="--layout middlebury: the method name in disp0<NAME>.pfm (letters, digits; default CB)")
    parser.add_argument("--threads", type=int, default=None, help="onnxruntime intra-op threads (default: all cores)")
    parser.add_argument("--provider", action="append", default=None, help="onnxruntime execution provider (repeatable)")
    parser.add_argument("--overwrite", action="store_true", help="redo frames whose output exists")
    parser.add_argument("--skip-missing", action="store_true", help="use only the complete frames of the dataset")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def add_table_args(t) -> None:
    """Arguments of ``confbench table``."""
    t.add_argument("run", help="a results folder written by 'confbench run'")
    t.add_argument("--paper", action="store_true",
                   help="Table II in the paper's shape (EPE, CCNN, LGC, OTB, SEDNet, DDCV, optimal; each column "
                        "the method it names, its weights in the notes), ready for a paper")
    t.add_argument("--methods", default=None, help="with --paper: these method labels as the columns, in this order")
    t.add_argument("--which", choices=["2", "3", "all"], default="all", help="which table to print (not with --paper)")
    t.add_argument("--format", choices=["md", "tex", "csv"], default="md",
                   help="md: Markdown; tex: booktabs LaTeX (notes as text below the tabular); csv: the numbers")
    t.add_argument("--out", default=None,
                   help="write here instead of only printing: with --paper a file, else a folder for every "
                        "table file (nothing is written into the run folder)")
    t.add_argument("--compare-paper", action="store_true", help="put the paper's published figures beside, labelled")


def add_models_args(mo) -> None:
    """Arguments of ``confbench models``."""
    from ..errors import TRUST_FLAG

    mo.add_argument("action", nargs="?", choices=["list", "fetch", "convert"], default="list",
                    help="list the registry and the model cache, fetch a model, or convert one (default list)")
    mo.add_argument("name", nargs="?", help="the model: a registry name, or ccnn-official / pydnet++ / sednet to convert")
    mo.add_argument("file", nargs="?", help="convert sednet: SEDNet's test_outputs_<epoch>.pth")
    mo.add_argument("--sha256", default=None, help="expected checksum (for entries without a known one)")
    mo.add_argument("--checkpoint", default=None, help="convert ccnn-official: the official TF checkpoint (folder or prefix)")
    mo.add_argument("--tflite", default=None, help="convert pydnet++: the optimized_pydnet++.tflite file")
    mo.add_argument("--tf2onnx-python", default=None, help="convert pydnet++: a python with tf2onnx + tensorflow-cpu")
    mo.add_argument("--out-dir", "--out", dest="out_dir", default=None,
                    help="convert: write here (default: the model cache; sednet: ./<file stem>_log_sigma)")
    mo.add_argument("--list", default=None, help="convert sednet: the test file list the SEDNet run used")
    mo.add_argument("--datapath", default=None, help="convert sednet: dataset root, to remove KITTI padding")
    mo.add_argument("--disp-out", default=None, help="convert sednet: also write the disparities here")
    mo.add_argument(TRUST_FLAG, action="store_true",
                    help="convert sednet: load with torch.load(weights_only=False), running the file's pickle "
                         "(only a file you trust; recorded in the output)")
