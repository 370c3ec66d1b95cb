"""LLVM IR text of the explicit-SIMD DDCV kernels (paper variant, uniform weights).

Two instruction-set designs, each a :class:`Isa`:

* ``AVX512``: 16 float32 lanes (one zmm = 16 consecutive pixels of a row); compares write
  mask registers (``llvm.x86.avx512.mask.cmp.ps.512``: a masked compare ANDs for free) and
  the vote counts are masked ``vpsubw acc, -1`` (inline asm). The q-side counts go to
  32-lane uint16 windows shifted by ``8 + dj`` lanes per pair (a mask shift).
* ``AVX2``: 8 float32 lanes (one ymm), no mask registers. Designed for 8-lane registers: a
  pair (p, q = p + (a, b)) is evaluated for the *q* tile, so q's counts (one <8 x i32>
  accumulator per row a) need no shift; p's votes are summed per dj over the rows first and
  then shifted once per dj into a 24-lane window (11 shifts per tile instead of one per pair),
  carried to the next tile in registers. Vote masks are the compare's all-ones lanes,
  counted by subtracting them.

Every kernel uses only IEEE-exact operations (fsub, fmul, fabs, ordered compares, fadd in a
fixed order, integer adds; no fast-math flags, no FMA contraction), so it computes bitwise
what :mod:`.reference` computes. Inputs are NaN-padded float32 copies (``PAD`` columns left
and right, ``reach`` rows below, see ``kernels_numba.prep_paper_padded_rows``): a window
offset that leaves the image meets a NaN, which adds +0 to a gamma sum (identical to skipping
it, every term being >= +0) and never votes, so there is no border code. Offsets are
(di, dj) pixel pairs of the forward half-window (di > 0, or di == 0 and dj > 0).
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Isa:
    """One explicit-SIMD design: ``lanes`` float32 pixels per vector of ``bits`` bits;
    ``masked``: AVX-512 mask-register idioms; ``need``: LLVM CPU features it requires."""
    name: str
    lanes: int
    bits: int
    masked: bool
    need: tuple

    def describe(self) -> str:
        reg = "zmm" if self.bits == 512 else "ymm"
        return f"{self.name} ({self.lanes} x f32 lanes, {self.bits}-bit {reg})"


AVX512 = Isa("avx512", 16, 512, True, ("avx512f", "avx512bw", "avx512vl"))
AVX2 = Isa("avx2", 8, 256, False, ("avx", "avx2"))
ISAS = {i.name: i for i in (AVX512, AVX2)}

#: left/right padding of the NaN-padded maps, pixels (>= the gamma window's reach)
PAD = 16
#: horizontal reach the vote kernels allow (their q-side / p-side windows: tile ± 8 lanes)
VOTE_REACH = 8

_CMP = {"ole": 18, "olt": 17, "oge": 29, "ogt": 30}  # _CMP_*_OQ predicates of vcmpps


def layout(W: int, isa: Isa):
    """(ntiles, Wp): ``isa.lanes``-pixel tiles per row and the padded row length."""
    nt = -(-W // isa.lanes)
    return nt, PAD + nt * isa.lanes + PAD


def _vec(n, ty):
    return f"<{n} x {ty}>"


def _const(n, ty, value):
    return "<" + ", ".join([f"{ty} {value}"] * n) + ">"


class _IR:
    """Tiny SSA text writer: ``e(expr)`` returns a fresh register holding ``expr``."""

    def __init__(self, isa: Isa):
        self.lines = []
        self.n = 0
        self.isa = isa
        self.VF = _vec(isa.lanes, "float")

    def e(self, expr):
        self.n += 1
        r = f"%v{self.n}"
        self.lines.append(f"  {r} = {expr}")
        return r

    def raw(self, *lines):
        self.lines.extend(lines)

    def splat(self, scalar):
        v = self.e(f"insertelement {self.VF} poison, float {scalar}, i32 0")
        return self.e(f"shufflevector {self.VF} {v}, {self.VF} poison, <{self.isa.lanes} x i32> zeroinitializer")

    def fabs(self, x):
        return self.e(f"call {self.VF} @llvm.fabs.v{self.isa.lanes}f32({self.VF} {x})")

    def load(self, base, j, off):
        jj = self.e(f"add i64 {j}, {off}") if off else j
        return self.e(f"load {self.VF}, ptr {self.e(f'getelementptr float, ptr {base}, i64 {jj}')}, align 4")

    def row_ptr(self, ptr, ty, row, width, col):
        """Address of ``ptr[(row) * width + col]`` (elements of type ``ty``)."""
        k = self.e(f"add i64 {self.e(f'mul i64 {row}, {width}')}, {col}")
        return self.e(f"getelementptr {ty}, ptr {ptr}, i64 {k}")

    def text(self, subst=None, decls=""):
        s = "\n".join(self.lines)
        for k, v in (subst or {}).items():
            s = s.replace(k, v)
        b, n = self.isa.bits, self.isa.lanes
        return (s + f'\nattributes #0 = {{ nounwind "min-legal-vector-width"="{b}" '
                f'"prefer-vector-width"="{b}" }}\n'
                f"declare {self.VF} @llvm.fabs.v{n}f32({self.VF})\n" + decls)


def _tile_head(ir, tile_phis):
    """Tile loop t in [0, nt); ``tile_phis``: (name, type, init) values carried across tiles,
    their back-edge value spelled ``%NEXT_<name>`` (substituted by ``_IR.text``)."""
    ir.raw("  br label %tile", "tile:", "  %t = phi i64 [0, %rowbody], [%tnext, %tilebody]")
    for name, ty, init in tile_phis:
        ir.raw(f"  %{name} = phi {ty} [{init}, %rowbody], [%NEXT_{name}, %tilebody]")
    ir.raw("  %tc = icmp slt i64 %t, %nt", "  br i1 %tc, label %tilebody, label %rowend", "tilebody:")


def _qaligned_tile_head(ir, base, rows):
    """Tile head of the q-aligned vote designs (paper and reference variant): the tile loop
    carrying p's 2N-lane window (``%c0``, ``%c1``), the tile's column ``j``, q's (R, D) values
    per row a, zeroed q accumulators per row, and the window widened to 3N lanes (zeros above)
    for this tile's shifted sums. Returns (j, qv, qacc, win)."""
    N = ir.isa.lanes
    VI = f"<{N} x i32>"
    _tile_head(ir, (("c0", VI, "zeroinitializer"), ("c1", VI, "zeroinitializer")))
    j = ir.e(f"mul i64 %t, {N}")
    qv = {a: (ir.load(base[a][0], j, 0), ir.load(base[a][1], j, 0)) for a in rows}
    qacc = {a: "zeroinitializer" for a in rows}
    lo = ", ".join(f"i32 {k}" for k in range(2 * N))
    c01 = ir.e(f"shufflevector {VI} %c0, {VI} %c1, <{2 * N} x i32> <{lo}>")
    idx = ", ".join(f"i32 {k if k < 2 * N else 2 * N}" for k in range(3 * N))
    win = ir.e(f"shufflevector <{2 * N} x i32> {c01}, <{2 * N} x i32> zeroinitializer, <{3 * N} x i32> <{idx}>")
    return j, qv, qacc, win


def _row_head(ir):
    ir.raw("  br label %row", "row:", "  %i = phi i64 [%r0, %entry], [%inext, %rowlatch]",
           "  %ic = icmp slt i64 %i, %r1", "  br i1 %ic, label %rowbody, label %exit", "rowbody:")


def _close_loops(ir, rowend_lines=()):
    """Close the tile loop; ``rowend_lines`` (may hold blocks of their own) run after each
    row's tiles, then the row loop's latch."""
    ir.raw("  %tnext = add i64 %t, 1", "  br label %tile", "rowend:", *rowend_lines,
           "  br label %rowlatch", "rowlatch:", "  %inext = add i64 %i, 1", "  br label %row",
           "exit:", "  ret void", "}")


def _map_rows(ir, rows):
    """Per window row a: pointers to R and D at column PAD of padded row i + a."""
    base = {}
    for a in rows:
        ia = ir.e(f"add i64 %i, {a}")
        base[a] = (ir.row_ptr("%R", "float", ia, "%Wp", PAD), ir.row_ptr("%D", "float", ia, "%Wp", PAD))
    return base


def ir_gamma(offsets, isa: Isa) -> str:
    """IR of ``kernel(R, D, Wp, r0, r1, nt, rowsR, rowsD)``: for each row i in [r0, r1) and
    each pixel p of its ``nt`` tiles, the float32 sum over ``offsets`` (in this order) of
    ``x if x > 0 else 0``, x = |R(p) - R(p + o)| (the same for D), then the float64 sum of
    these per-pixel sums in column order (a scalar chain in the shadow of the vector work),
    written to ``rowsR[i]`` / ``rowsD[i]``. With mask registers the NaN test is one ordered
    compare of both differences and two masked adds (R and D are NaN at the same pixels, so
    a difference is NaN exactly when the pair is invalid; adding +0 or nothing is the same)."""
    ir = _IR(isa)
    VF, N = ir.VF, isa.lanes
    ir.raw(f"define void @kernel(ptr noalias %R, ptr noalias %D, i64 %Wp, i64 %r0, i64 %r1, "
           "i64 %nt, ptr noalias %rowsR, ptr noalias %rowsD) #0 {", "entry:")
    _row_head(ir)
    base = _map_rows(ir, sorted({a for a, _ in offsets} | {0}))
    _tile_head(ir, (("sumR", "double", "0.0"), ("sumD", "double", "0.0")))
    j = ir.e(f"mul i64 %t, {N}")
    pr, pd = ir.load(base[0][0], j, 0), ir.load(base[0][1], j, 0)
    acc = {"R": "zeroinitializer", "D": "zeroinitializer"}
    for a, b in offsets:
        qr, qd = ir.load(base[a][0], j, b), ir.load(base[a][1], j, b)
        dr, dd = ir.e(f"fsub {VF} {pr}, {qr}"), ir.e(f"fsub {VF} {pd}, {qd}")
        ok = ir.e(f"fcmp ord {VF} {dr}, {dd}") if isa.masked else None
        for name, d in (("R", dr), ("D", dd)):
            x = ir.fabs(d)
            if isa.masked:
                s = ir.e(f"fadd {VF} {acc[name]}, {x}")
                acc[name] = ir.e(f"select <{N} x i1> {ok}, {VF} {s}, {VF} {acc[name]}")
            else:
                c = ir.e(f"fcmp ogt {VF} {x}, zeroinitializer")
                y = ir.e(f"select <{N} x i1> {c}, {VF} {x}, {VF} zeroinitializer")
                acc[name] = ir.e(f"fadd {VF} {acc[name]}, {y}")
    nxt = {}
    for name in ("R", "D"):
        tot = f"%sum{name}"
        for lane in range(N):
            x = ir.e(f"fpext float {ir.e(f'extractelement {VF} {acc[name]}, i32 {lane}')} to double")
            tot = ir.e(f"fadd double {tot}, {x}")
        nxt[f"%NEXT_sum{name}"] = tot
    _close_loops(ir, ("  %pRi = getelementptr double, ptr %rowsR, i64 %i",
                      "  %pDi = getelementptr double, ptr %rowsD, i64 %i",
                      "  store double %sumR, ptr %pRi, align 8", "  store double %sumD, ptr %pDi, align 8"))
    return ir.text(nxt)


def _vote_conds(printed, th):
    """The two 'bad' conditions (pred on |dR|, threshold, pred on |dD|, threshold):
    prose: ``|dR| <= g_lo & |dD| > mild`` or ``|dR| >= g_hi & |dD| < jump``;
    as-printed: ``|dR| >= g_hi & |dD| > jump`` or ``|dR| <= g_lo & |dD| < mild``."""
    glo, ghi, mild, jump = th
    if printed:
        return (("oge", ghi, "ogt", jump), ("ole", glo, "olt", mild))
    return (("ole", glo, "ogt", mild), ("oge", ghi, "olt", jump))


def _vote(ir, pr, pd, qr, qd, th, printed):
    """<N x i1> vote of the pairs (p, q): ``F_RC & F_VC`` written as
    ``[dR·dD >= 0] & ~(bad1 | bad2)`` (for non-NaN values ``a > t | b <= u`` is
    ``~(a <= t & b > u)``; a NaN difference makes ``dR·dD >= 0`` false in both forms). With mask
    registers the compares are masked ones (the AND is free)."""
    VF, N = ir.VF, ir.isa.lanes
    dr, dd = ir.e(f"fsub {VF} {pr}, {qr}"), ir.e(f"fsub {VF} {pd}, {qd}")
    prod = ir.e(f"fmul {VF} {dr}, {dd}")
    adr, add = ir.fabs(dr), ir.fabs(dd)
    ones = _const(N, "i1", "true")
    conds = _vote_conds(printed, th)
    if ir.isa.masked:
        def cmp(x, t, pred, mask):
            return ir.e(f"call <16 x i1> @llvm.x86.avx512.mask.cmp.ps.512({VF} {x}, {VF} {t}, "
                        f"i32 {_CMP[pred]}, <16 x i1> {mask}, i32 4)")

        bad = [cmp(add, tb, cb, cmp(adr, ta, ca, ones)) for ca, ta, cb, tb in conds]
        good = ir.e(f"xor <16 x i1> {ir.e(f'or <16 x i1> {bad[0]}, {bad[1]}')}, {ones}")
        return cmp(prod, "zeroinitializer", "oge", good)
    bad = [ir.e(f"and <{N} x i1> {ir.e(f'fcmp {ca} {VF} {adr}, {ta}')}, {ir.e(f'fcmp {cb} {VF} {add}, {tb}')}")
           for ca, ta, cb, tb in conds]
    rc = ir.e(f"fcmp oge {VF} {prod}, zeroinitializer")
    nb = ir.e(f"xor <{N} x i1> {ir.e(f'or <{N} x i1> {bad[0]}, {bad[1]}')}, {ones}")
    return ir.e(f"and <{N} x i1> {rc}, {nb}")


_VOTE_ARGS = ("ptr noalias %R, ptr noalias %D, i64 %Wp, i64 %r0, i64 %r1, i64 %nt, "
              "ptr noalias %buf, i64 %Wb, float %glo, float %ghi, float %mild, float %jump")
#: extra arguments of the fused vote kernels (``fuse=True``, dilation 1): column-count scratch,
#: output C (H, W) float32, image width, leading rows of the block not to finalise, centre
#: vote (0 or 1), an all-NaN padding row of D
_FUSE_ARGS = ", ptr noalias %cs, ptr noalias %out, i64 %W, i64 %skip, float %cc, i64 %nanrow"


def _finalize_row(ir, radius, n0):
    """IR lines run after row i's votes are complete (``fuse``): slide the column counts of
    valid pixels ``cs`` (rows i - radius .. i + radius, all padded columns) down one row, then
    for each tile ``m = Σ_b cs[j + b] - 1`` (valid neighbours of a valid centre) and
    ``C = (votes + cc) / (m + cc)`` (float32 of exact integers), 0 where the centre is invalid
    or m <= 0, stored with a lane mask inside the image width. Rows ``i - r0 < skip`` (the
    first rows of a block, which also get votes from the previous block) are left to the
    separate merge. Bitwise ``kernels_numba.merge_votes_rows``."""
    N, VF = ir.isa.lanes, ir.VF
    VI = _vec(N, "i32")
    f = _IR(ir.isa)
    f.n = n0
    ib = f.e(f"add i64 %i, {radius}")
    ia = f.e(f"sub i64 %i, {radius + 1}")
    iae = f.e(f"select i1 {f.e(f'icmp sge i64 {ia}, 0')}, i64 {ia}, i64 %nanrow")
    pb, pa = f.row_ptr("%D", "float", ib, "%Wp", 0), f.row_ptr("%D", "float", iae, "%Wp", 0)
    nct = f.e(f"udiv i64 %Wp, {N}")
    f.raw("  br label %cloop", "cloop:", "  %ct = phi i64 [0, %rowend], [%ctn, %cbody]",
          f"  %cc1 = icmp slt i64 %ct, {nct}", "  br i1 %cc1, label %cbody, label %fin", "cbody:")
    jc = f.e(f"mul i64 %ct, {N}")

    def valid(p, j):
        x = f.load(p, j, 0)
        return f.e(f"zext <{N} x i1> {f.e(f'fcmp ord {VF} {x}, {x}')} to {VI}")

    vb, va = valid(pb, jc), valid(pa, jc)
    pc = f.e(f"getelementptr i32, ptr %cs, i64 {jc}")
    c = f.e(f"load {VI}, ptr {pc}, align 4")
    c2 = f.e(f"sub {VI} {f.e(f'add {VI} {c}, {vb}')}, {va}")
    f.raw(f"  store {VI} {c2}, ptr {pc}, align 4",
          "  %ctn = add i64 %ct, 1", "  br label %cloop", "fin:")
    li = f.e("sub i64 %i, %r0")
    f.raw(f"  br i1 {f.e(f'icmp slt i64 {li}, %skip')}, label %rowlatch, label %fhead", "fhead:")
    bufrow = f.row_ptr("%buf", "i16", li, "%Wb", PAD)
    drow = f.row_ptr("%D", "float", "%i", "%Wp", PAD)
    orow = f.row_ptr("%out", "float", "%i", "%W", 0)
    cc = f.splat("%cc")
    f.raw("  br label %floop", "floop:", "  %ft = phi i64 [0, %fhead], [%ftn, %fbody]",
          "  %fc = icmp slt i64 %ft, %nt", "  br i1 %fc, label %fbody, label %rowlatch", "fbody:")
    j = f.e(f"mul i64 %ft, {N}")
    m = _const(N, "i32", -1)
    for b in range(-radius, radius + 1):
        pcb = f.e(f"getelementptr i32, ptr %cs, i64 {f.e(f'add i64 {j}, {PAD + b}')}")
        m = f.e(f"add {VI} {m}, {f.e(f'load {VI}, ptr {pcb}, align 4')}")
    pv = f.e(f"getelementptr i16, ptr {bufrow}, i64 {j}")
    VH = _vec(N, "i16")
    votes = f.e(f"uitofp {VH} {f.e(f'load {VH}, ptr {pv}, align 2')} to {VF}")
    num, den = f.e(f"fadd {VF} {votes}, {cc}"), f.e(f"fadd {VF} {f.e(f'sitofp {VI} {m} to {VF}')}, {cc}")
    d = f.load(drow, j, 0)
    ok = f.e(f"and <{N} x i1> {f.e(f'fcmp ord {VF} {d}, {d}')}, {f.e(f'icmp sgt {VI} {m}, zeroinitializer')}")
    res = f.e(f"select <{N} x i1> {ok}, {VF} {f.e(f'fdiv {VF} {num}, {den}')}, {VF} zeroinitializer")
    lanes = "<" + ", ".join(f"i64 {k}" for k in range(N)) + ">"
    jv = f.e(f"shufflevector <{N} x i64> {f.e(f'insertelement <{N} x i64> poison, i64 {j}, i32 0')}, "
             f"<{N} x i64> poison, <{N} x i32> zeroinitializer")
    wv = f.e(f"shufflevector <{N} x i64> {f.e(f'insertelement <{N} x i64> poison, i64 %W, i32 0')}, "
             f"<{N} x i64> poison, <{N} x i32> zeroinitializer")
    inside = f.e(f"icmp slt <{N} x i64> {f.e(f'add <{N} x i64> {jv}, {lanes}')}, {wv}")
    po = f.e(f"getelementptr float, ptr {orow}, i64 {j}")
    f.raw(f"  call void @llvm.masked.store.v{N}f32.p0({VF} {res}, ptr {po}, i32 4, <{N} x i1> {inside})",
          "  %ftn = add i64 %ft, 1", "  br label %floop", "fdone:")  # (unreachable)
    decl = f"declare void @llvm.masked.store.v{N}f32.p0({VF}, ptr, i32, <{N} x i1>)\n"
    return f.lines, decl


def _vote_prologue(ir, offsets, fuse=False):
    """Function head, thresholds, row loop, per-row map and buffer pointers (buffer row
    ``i - r0 + a`` at column PAD + ``boff``). Returns (th, base, bbase, rows)."""
    ir.raw(f"define void @kernel({_VOTE_ARGS}{_FUSE_ARGS if fuse else ''}) #0 {{", "entry:")
    th = tuple(ir.splat(x) for x in ("%glo", "%ghi", "%mild", "%jump"))
    _row_head(ir)
    rows = sorted({a for a, _ in offsets} | {0})
    base = _map_rows(ir, rows)
    li = ir.e("sub i64 %i, %r0")
    bbase = {a: ir.row_ptr("%buf", "i16", ir.e(f"add i64 {li}, {a}"), "%Wb", PAD) for a in rows}
    return th, base, bbase, rows


def _masked_inc(ir, acc, mask, n):
    """``acc + 1`` where ``mask`` (``<n x i1>``): one masked ``vpsubw acc, -1`` (inline asm;
    LLVM would otherwise materialise the mask as a vector and subtract, two operations)."""
    ty = _vec(n, "i16")
    return ir.e(f'call {ty} asm "vpsubw $2, $1, $0 {{$3}}", "=v,v,v,^Yk,0"'
                f"({ty} {acc}, {ty} {_const(n, 'i16', -1)}, <{n} x i1> {mask}, {ty} {acc})")


def _rmw(ir, ptr, ty, value, align):
    old = ir.e(f"load {ty}, ptr {ptr}, align {align}")
    ir.raw(f"  store {ty} {ir.e(f'add {ty} {old}, {value}')}, ptr {ptr}, align {align}")


def ir_votes_avx512(offsets, printed, fuse=False) -> str:
    """IR of ``kernel(R, D, Wp, r0, r1, nt, buf, Wb, g_lo, g_hi, mild, jump)`` (16 lanes,
    mask registers): votes of rows [r0, r1) into the block's private uint16 buffer (row
    ``i - r0`` at ``buf + (i - r0)·Wb``, column ``PAD + j``). Each forward pair (p, p + (a, b))
    once per 16-pixel tile of p; its mask counts for p (a register) and, shifted by ``8 + b``
    lanes, for q in a 32-lane window of row i + a covering columns [j - 8, j + 24) (a register
    per a); after the tile each window is added to the buffer once. Needs |b| <= VOTE_REACH."""
    ir = _IR(AVX512)
    th, base, bbase, rows = _vote_prologue(ir, offsets, fuse)
    _tile_head(ir, ())
    j = ir.e("mul i64 %t, 16")
    pr, pd = ir.load(base[0][0], j, 0), ir.load(base[0][1], j, 0)
    acc = "zeroinitializer"
    win = {a: "zeroinitializer" for a in rows}
    for a, b in offsets:
        v = _vote(ir, pr, pd, ir.load(base[a][0], j, b), ir.load(base[a][1], j, b), th, printed)
        m = ir.e(f"zext i16 {ir.e(f'bitcast <16 x i1> {v} to i16')} to i32")
        mk = ir.e(f"bitcast i32 {ir.e(f'shl i32 {m}, {8 + b}')} to <32 x i1>")
        acc = _masked_inc(ir, acc, v, 16)
        win[a] = _masked_inc(ir, win[a], mk, 32)
    lanes = ", ".join(f"i32 {16 + (k - 8) if 8 <= k < 24 else 0}" for k in range(32))
    pw = ir.e(f"shufflevector <16 x i16> zeroinitializer, <16 x i16> {acc}, <32 x i32> <{lanes}>")
    win[0] = ir.e(f"add <32 x i16> {win[0]}, {pw}")
    for a in rows:
        jj = ir.e(f"sub i64 {j}, 8")
        _rmw(ir, ir.e(f"getelementptr i16, ptr {bbase[a]}, i64 {jj}"), "<32 x i16>", win[a], 2)
    fin, decl = _finalize_row(ir, max(a for a, _ in offsets), ir.n + 10_000) if fuse else ((), "")
    _close_loops(ir, fin)
    return ir.text(decls="declare <16 x i1> @llvm.x86.avx512.mask.cmp.ps.512(<16 x float>, "
                         "<16 x float>, i32, <16 x i1>, i32)\n" + decl)


def _place(ir, v, shift, n):
    """<n x i32> ``v`` at lanes [shift, shift + n) of a zero <3n x i32>."""
    idx = ", ".join(f"i32 {k - shift if shift <= k < shift + n else n}" for k in range(3 * n))
    return ir.e(f"shufflevector <{n} x i32> {v}, <{n} x i32> zeroinitializer, <{3 * n} x i32> <{idx}>")


def _part(ir, w, k, n):
    idx = ", ".join(f"i32 {n * k + t}" for t in range(n))
    return ir.e(f"shufflevector <{3 * n} x i32> {w}, <{3 * n} x i32> poison, <{n} x i32> <{idx}>")


def _add_to_buf(ir, row_ptr, j, off, v32, n):
    """buffer[row, PAD + j + off : +n] += trunc(v32) (uint16 counts)."""
    jj = ir.e(f"add i64 {j}, {off}") if off else j
    _rmw(ir, ir.e(f"getelementptr i16, ptr {row_ptr}, i64 {jj}"), f"<{n} x i16>",
         ir.e(f"trunc <{n} x i32> {v32} to <{n} x i16>"), 2)


def ir_votes_qaligned(offsets, printed, isa: Isa, fuse=False) -> str:
    """IR of the same ``kernel(...)`` as :func:`ir_votes_avx512`, the design for registers
    without masks (``AVX2``, N = 8 lanes; any ``isa``): for each N-pixel tile of q columns
    [j, j + N) and each forward offset (a, b), the pairs (p = q - (a, b), q) with p in row i.
    q's counts are one <N x i32> accumulator per row a (no shift); p's votes are summed per b
    over the rows a (no shift), then each per-b sum is shifted once into a 3N-lane window of
    row i covering [j - N, j + 2N) that is carried to the next tile in registers; after the
    tile the finished N columns [j - N, j) and the q accumulators are added to the buffer.
    Same pairs, same integer counts as the reference. Needs |b| <= VOTE_REACH <= N."""
    ir = _IR(isa)
    N = isa.lanes
    VI = f"<{N} x i32>"
    th, base, bbase, rows = _vote_prologue(ir, offsets, fuse)
    j, qv, qacc, win = _qaligned_tile_head(ir, base, rows)
    for b in sorted({b for _, b in offsets}):
        pr, pd = ir.load(base[0][0], j, -b), ir.load(base[0][1], j, -b)
        ps = "zeroinitializer"
        for a in [a for a, bb in offsets if bb == b]:
            v = ir.e(f"zext <{N} x i1> {_vote(ir, pr, pd, qv[a][0], qv[a][1], th, printed)} to {VI}")
            ps = ir.e(f"add {VI} {ps}, {v}")
            qacc[a] = ir.e(f"add {VI} {qacc[a]}, {v}")
        win = ir.e(f"add <{3 * N} x i32> {win}, {_place(ir, ps, N - b, N)}")
    win = ir.e(f"add <{3 * N} x i32> {win}, {_place(ir, qacc[0], N, N)}")
    _add_to_buf(ir, bbase[0], j, -N, _part(ir, win, 0, N), N)
    for a in rows[1:]:
        _add_to_buf(ir, bbase[a], j, 0, qacc[a], N)
    nxt = {"%NEXT_c0": _part(ir, win, 1, N), "%NEXT_c1": _part(ir, win, 2, N)}
    tail = _IR(isa)
    tail.n = ir.n + 10_000
    jn = tail.e(f"mul i64 %nt, {N}")
    _add_to_buf(tail, bbase[0], jn, -N, "%c0", N)
    _add_to_buf(tail, bbase[0], jn, 0, "%c1", N)
    fin, decl = _finalize_row(ir, max(a for a, _ in offsets), tail.n + 10_000) if fuse else ((), "")
    _close_loops(ir, tail.lines + list(fin))
    if isa.masked:
        decl += ("declare <16 x i1> @llvm.x86.avx512.mask.cmp.ps.512(<16 x float>, <16 x float>, i32, "
                 "<16 x i1>, i32)\n")
    return ir.text(nxt, decls=decl)


#: the vote design per ISA: "window" (shift each pair's mask into q's windows, masked counts;
#: AVX-512 only) or "qaligned" (:func:`ir_votes_qaligned`)
VOTE_DESIGN = {"avx512": "window", "avx2": "qaligned"}


def ir_votes(offsets, printed, isa: Isa, fuse=False) -> str:
    """The vote kernel's IR for ``isa`` (see :func:`ir_votes_avx512`, :func:`ir_votes_qaligned`);
    ``fuse`` (dilation-1 windows): rows also finalised in the kernel (:func:`_finalize_row`)."""
    if VOTE_DESIGN[isa.name] == "window":
        return ir_votes_avx512(offsets, printed, fuse)
    return ir_votes_qaligned(offsets, printed, isa, fuse)

