"""LLVM IR text of the reference variant's explicit-SIMD kernels (``ddcv-ref``; AVX-512 and
AVX2 designs).

The maps are column-permuted (``runtime.ref_layout``: each residue class of the columns
modulo the dilation stored contiguously, NaN between the classes and around), so that a
horizontal step of one dilated tap is one column and the paper kernels' tile machinery
(:mod:`.irgen`) applies. Same exactness rules as there: IEEE-exact operations only, integer
against-weights, float64 weight sums in the reference's order; a tap outside the image meets
NaN (no vote, +0 to a weight sum).
"""
from __future__ import annotations

import struct

from .irgen import (_CMP, AVX512, PAD, Isa, _close_loops, _const, _IR, _map_rows, _part, _place,
                    _qaligned_tile_head, _rmw, _row_head, _tile_head)


_REF_ARGS = ("ptr noalias %R, ptr noalias %D, i64 %Wp, i64 %r0, i64 %r1, i64 %nt, ptr noalias %buf, "
             "i64 %Wb, float %tdir, float %tjump, float %tstable, float %flat, float %jump")


def _ref_against(ir, pr, pd, qr, qd, th):
    """<N x i1> against-vote of the reference variant (``dR = R(q) - R(p)``,
    ``dD = D(q) - D(p)``): ``dR > t_dir & dD < 0 | dR < -t_dir & dD > 0 | |dR| > t_jump &
    |dD| < flat | |dR| < t_stable & |dD| > jump`` (NaN: false). The first two rules are
    evaluated as ``|dR| > t_dir & |dD| > 0 & signbit(dR) != signbit(dD)`` (the sign test an
    integer compare of ``dR xor dD`` with 0), the same for every t_dir >= 0, +inf or NaN
    (t_dir = direction_factor·γ, both >= 0): ``|dR| > t_dir`` makes dR non-zero and not NaN
    (and of the sign of the rule it meets), ``|dD| > 0`` makes dD non-zero and not NaN, and
    opposite sign bits are then opposite signs. With mask registers the compares are masked
    (the AND is free); without, ANDed."""
    VF, N = ir.VF, ir.isa.lanes
    B, VI = f"<{N} x i1>", f"<{N} x i32>"
    tdir, tjump, tstable, flat, jump = th
    dr, dd = ir.e(f"fsub {VF} {qr}, {pr}"), ir.e(f"fsub {VF} {qd}, {pd}")
    adr, add = ir.fabs(dr), ir.fabs(dd)
    x = ir.e(f"xor {VI} {ir.e(f'bitcast {VF} {dr} to {VI}')}, {ir.e(f'bitcast {VF} {dd} to {VI}')}")
    sign = ir.e(f"icmp slt {VI} {x}, zeroinitializer")
    conds = ((add, "zeroinitializer", "ogt", adr, tdir, "ogt"), (add, flat, "olt", adr, tjump, "ogt"),
             (add, jump, "ogt", adr, tstable, "olt"))
    if ir.isa.masked:
        ones = _const(16, "i1", "true")

        def cmp(x, t, pred, mask):
            return ir.e(f"call <16 x i1> @llvm.x86.avx512.mask.cmp.ps.512({VF} {x}, {VF} {t}, "
                        f"i32 {_CMP[pred]}, <16 x i1> {mask}, i32 4)")

        c = [cmp(x, t, p, cmp(y, u, q, m)) for (x, t, p, y, u, q), m in zip(conds, (sign, ones, ones))]
    else:
        c = [ir.e(f"and {B} {ir.e(f'fcmp {q} {VF} {y}, {u}')}, {ir.e(f'fcmp {p} {VF} {x}, {t}')}")
             for x, t, p, y, u, q in conds]
        c[0] = ir.e(f"and {B} {c[0]}, {sign}")
    return ir.e(f"or {B} {ir.e(f'or {B} {c[0]}, {c[1]}')}, {c[2]}")


def _ref_prologue(ir, pairs):
    """Function head, thresholds, row loop, map rows and int32 buffer rows (``i - r0 + a``,
    column PAD). Returns (th, base, bbase, rows)."""
    ir.raw(f"define void @kernel({_REF_ARGS}) #0 {{", "entry:")
    th = tuple(ir.splat(x) for x in ("%tdir", "%tjump", "%tstable", "%flat", "%jump"))
    _row_head(ir)
    rows = sorted({a for a, _, _ in pairs} | {0})
    base = _map_rows(ir, rows)
    li = ir.e("sub i64 %i, %r0")
    bbase = {a: ir.row_ptr("%buf", "i32", ir.e(f"add i64 {li}, {a}"), "%Wb", PAD) for a in rows}
    return th, base, bbase, rows


_MASK_CMP_DECL = ("declare <16 x i1> @llvm.x86.avx512.mask.cmp.ps.512(<16 x float>, <16 x float>, i32, "
                  "<16 x i1>, i32)\n")


def ir_ref_votes_avx512(pairs) -> str:
    """IR of ``kernel(R, D, Wp, r0, r1, nt, buf, Wb, t_dir, t_jump, t_stable, flat, jump)``:
    the reference variant's against-weights of rows [r0, r1) into the block's int32 buffer,
    on column-permuted maps (each residue class of the columns modulo the dilation stored
    contiguously, so that a horizontal step of one dilated tap is one column; see
    ``runtime.ref_layout``). ``pairs``: forward (di rows, dj permuted columns, integer weight).
    Each pair once per 16-pixel tile of p (against-votes are symmetric); the weight is added
    where the vote is against to p's int32 sums (a register) and, shifted by ``8 + dj`` lanes,
    to a 32-lane int32 window of row i + di; after the tile each window is added to the
    buffer once. Integer sums: the same numbers as the reference. Needs |dj| <= VOTE_REACH."""
    ir = _IR(AVX512)
    th, base, bbase, rows = _ref_prologue(ir, pairs)
    _tile_head(ir, ())
    j = ir.e("mul i64 %t, 16")
    pr, pd = ir.load(base[0][0], j, 0), ir.load(base[0][1], j, 0)
    acc = "zeroinitializer"
    win = {a: "zeroinitializer" for a in rows}
    for a, b, w in pairs:
        v = _ref_against(ir, pr, pd, ir.load(base[a][0], j, b), ir.load(base[a][1], j, b), th)
        m = ir.e(f"zext i16 {ir.e(f'bitcast <16 x i1> {v} to i16')} to i32")
        mk = ir.e(f"bitcast i32 {ir.e(f'shl i32 {m}, {8 + b}')} to <32 x i1>")
        w16, w32 = _const(16, "i32", w), _const(32, "i32", w)
        inc = ir.e(f"add <16 x i32> {acc}, {w16}")
        acc = ir.e(f"select <16 x i1> {v}, <16 x i32> {inc}, <16 x i32> {acc}")
        winc = ir.e(f"add <32 x i32> {win[a]}, {w32}")
        win[a] = ir.e(f"select <32 x i1> {mk}, <32 x i32> {winc}, <32 x i32> {win[a]}")
    lanes = ", ".join(f"i32 {16 + (k - 8) if 8 <= k < 24 else 0}" for k in range(32))
    pw = ir.e(f"shufflevector <16 x i32> zeroinitializer, <16 x i32> {acc}, <32 x i32> <{lanes}>")
    win[0] = ir.e(f"add <32 x i32> {win[0]}, {pw}")
    for a in rows:
        jj = ir.e(f"sub i64 {j}, 8")
        _rmw(ir, ir.e(f"getelementptr i32, ptr {bbase[a]}, i64 {jj}"), "<32 x i32>", win[a], 4)
    _close_loops(ir)
    return ir.text(decls=_MASK_CMP_DECL)


def ir_ref_votes_qaligned(pairs, isa: Isa) -> str:
    """IR of the same ``kernel(...)`` as :func:`ir_ref_votes_avx512`, the design for registers
    without masks (``AVX2``, N = 8 lanes; generated for any ``isa``), the reference variant's
    form of ``irgen.ir_votes_qaligned``: for each N-pixel tile of q columns [j, j + N) and each
    forward pair (a, b, w), the pairs (p = q - (a, b), q) with p in row i. The against mask
    (all-ones lanes) ANDed with the splat weight w is added to q's <N x i32> accumulator of
    row a (no shift) and to p's sum of this b over the rows a (no shift); each per-b sum is
    then shifted once into a 3N-lane window of row i covering [j - N, j + 2N), carried to the
    next tile in registers; after the tile the finished N columns [j - N, j) and the q
    accumulators are added to the int32 buffer. Integer sums: the same numbers as the
    reference. Needs |b| <= VOTE_REACH <= N."""
    ir = _IR(isa)
    N = isa.lanes
    VI = f"<{N} x i32>"
    th, base, bbase, rows = _ref_prologue(ir, pairs)
    j, qv, qacc, win = _qaligned_tile_head(ir, base, rows)
    for b in sorted({b for _, b, _ in pairs}):
        pr, pd = ir.load(base[0][0], j, -b), ir.load(base[0][1], j, -b)
        ps = "zeroinitializer"
        for a, w in [(a, w) for a, bb, w in pairs if bb == b]:
            ag = _ref_against(ir, pr, pd, qv[a][0], qv[a][1], th)
            if isa.masked:  # two masked adds of the splat weight
                wv = _const(N, "i32", w)
                ps, qacc[a] = (ir.e(f"select <{N} x i1> {ag}, {VI} {ir.e(f'add {VI} {x}, {wv}')}, {VI} {x}")
                               for x in (ps, qacc[a]))
            else:  # the weight where against (all-ones lanes AND w), added to both sums
                v = ir.e(f"and {VI} {ir.e(f'sext <{N} x i1> {ag} to {VI}')}, {_const(N, 'i32', w)}")
                ps = ir.e(f"add {VI} {ps}, {v}")
                qacc[a] = ir.e(f"add {VI} {qacc[a]}, {v}")
        win = ir.e(f"add <{3 * N} x i32> {win}, {_place(ir, ps, N - b, N)}")
    win = ir.e(f"add <{3 * N} x i32> {win}, {_place(ir, qacc[0], N, N)}")

    def add_to_buf(ir, a, jj, v):  # buffer[row a, PAD + jj : + N] += v (int32)
        _rmw(ir, ir.e(f"getelementptr i32, ptr {bbase[a]}, i64 {jj}"), VI, v, 4)

    add_to_buf(ir, 0, ir.e(f"sub i64 {j}, {N}"), _part(ir, win, 0, N))
    for a in rows[1:]:
        add_to_buf(ir, a, j, qacc[a])
    nxt = {"%NEXT_c0": _part(ir, win, 1, N), "%NEXT_c1": _part(ir, win, 2, N)}
    tail = _IR(isa)
    tail.n = ir.n + 10_000
    jn = tail.e(f"mul i64 %nt, {N}")
    add_to_buf(tail, 0, tail.e(f"sub i64 {jn}, {N}"), "%c0")
    add_to_buf(tail, 0, jn, "%c1")
    _close_loops(ir, tail.lines)
    return ir.text(nxt, decls=_MASK_CMP_DECL if isa.masked else "")


def ir_ref_votes_prmw(pairs, isa: Isa) -> str:
    """Variant of :func:`ir_ref_votes_qaligned` without the carried window: each per-b sum of
    p's weights is added straight to the buffer at columns [j - b, j - b + N) (one unaligned
    read-modify-write per b and tile). Same pairs, same integer sums."""
    ir = _IR(isa)
    N = isa.lanes
    VI = f"<{N} x i32>"
    th, base, bbase, rows = _ref_prologue(ir, pairs)
    _tile_head(ir, ())
    j = ir.e(f"mul i64 %t, {N}")
    qv = {a: (ir.load(base[a][0], j, 0), ir.load(base[a][1], j, 0)) for a in rows}
    qacc = {a: "zeroinitializer" for a in rows}

    def add_to_buf(a, jj, v):  # buffer[row a, PAD + jj : + N] += v (int32)
        _rmw(ir, ir.e(f"getelementptr i32, ptr {bbase[a]}, i64 {jj}"), VI, v, 4)

    for b in sorted({b for _, b, _ in pairs}):
        pr, pd = ir.load(base[0][0], j, -b), ir.load(base[0][1], j, -b)
        ps = "zeroinitializer"
        for a, w in [(a, w) for a, bb, w in pairs if bb == b]:
            m = ir.e(f"sext <{N} x i1> {_ref_against(ir, pr, pd, qv[a][0], qv[a][1], th)} to {VI}")
            v = ir.e(f"and {VI} {m}, {_const(N, 'i32', w)}")
            ps = ir.e(f"add {VI} {ps}, {v}")
            qacc[a] = ir.e(f"add {VI} {qacc[a]}, {v}")
        add_to_buf(0, ir.e(f"sub i64 {j}, {b}") if b else j, ps)
    for a in rows:
        add_to_buf(a, j, qacc[a])
    _close_loops(ir)
    return ir.text(decls=_MASK_CMP_DECL if isa.masked else "")


#: the against-vote design per ISA: "window" (:func:`ir_ref_votes_avx512`; mask registers),
#: "qaligned" (:func:`ir_ref_votes_qaligned`) or "prmw" (:func:`ir_ref_votes_prmw`). Chosen by
#: measurement on a Skylake-SP host (kernel alone, thread CPU time, 375×1242): AVX-512
#: qaligned 40 ms/MP vs window 48; AVX2 prmw in kernels of 4 rows 82–109 vs qaligned 98–121
#: (every design is tested bitwise on AVX-512 hosts)
REF_VOTE_DESIGN = {"avx512": "qaligned", "avx2": "prmw"}


#: window rows (di) per compiled against-vote kernel by ISA: the AVX2 kernel for all 7 rows of
#: the default window keeps more values live than 16 ymm registers hold (its q tiles and
#: accumulators), so the pairs are split by row into kernels run one after the other on each
#: block (integer sums: the same numbers); None = one kernel
REF_ROWS_PER_KERNEL = {"avx512": None, "avx2": 4}


def ref_vote_groups(pairs, isa: Isa):
    """The forward pairs split into the kernels run for ``isa`` (:data:`REF_ROWS_PER_KERNEL`)."""
    n = REF_ROWS_PER_KERNEL[isa.name]
    if n is None:
        return [tuple(pairs)]
    rows = sorted({a for a, _, _ in pairs})
    return [tuple(p for p in pairs if p[0] in rows[k:k + n]) for k in range(0, len(rows), n)]


def ir_ref_votes(pairs, isa: Isa) -> str:
    """The reference variant's against-vote kernel IR for ``isa`` (by :data:`REF_VOTE_DESIGN`)."""
    if REF_VOTE_DESIGN[isa.name] == "window":
        return ir_ref_votes_avx512(pairs)
    if REF_VOTE_DESIGN[isa.name] == "prmw":
        return ir_ref_votes_prmw(pairs, isa)
    return ir_ref_votes_qaligned(pairs, isa)


def _f64(w):
    """An exact LLVM hex constant of the float64 ``w``."""
    return "0x" + struct.pack(">d", float(w)).hex().upper()


def ir_ref_den_h(w1, isa: Isa = AVX512) -> str:
    """IR of ``kernel(R, D, Wp, r0, r1, nt, hs, Whs)``: the first pass of the reference
    variant's weight sums on the column-permuted maps, ``hs = Σ_b w1[b]·valid(p + b)`` (b
    ascending, float64, valid = D and R not NaN: one ordered compare of the two; a tap outside
    the image meets NaN and adds +0, as skipping it) for the ``isa.lanes``-pixel tiles of rows
    [r0, r1), into ``hs`` (row stride Whs, column PAD + j). ``w1``: the 2r+1 float64 tap
    weights (exact hex constants)."""
    ir = _IR(isa)
    N = isa.lanes
    ir.raw("define void @kernel(ptr noalias %R, ptr noalias %D, i64 %Wp, i64 %r0, i64 %r1, i64 %nt, "
           "ptr noalias %hs, i64 %Whs) #0 {", "entry:")
    _row_head(ir)
    base = _map_rows(ir, [0])
    hrow = ir.row_ptr("%hs", "double", "%i", "%Whs", PAD)
    _tile_head(ir, ())
    j = ir.e(f"mul i64 %t, {N}")
    VD, r = f"<{N} x double>", len(w1) // 2
    acc = "zeroinitializer"
    for b, w in zip(range(-r, r + 1), w1):
        d, q = ir.load(base[0][1], j, b), ir.load(base[0][0], j, b)
        ok = ir.e(f"fcmp ord {ir.VF} {d}, {q}")
        wv = _const(N, "double", _f64(w))
        acc = ir.e(f"fadd {VD} {acc}, {ir.e(f'select <{N} x i1> {ok}, {VD} {wv}, {VD} zeroinitializer')}")
    ir.raw(f"  store {VD} {acc}, ptr {ir.e(f'getelementptr double, ptr {hrow}, i64 {j}')}, align 8")
    _close_loops(ir)
    return ir.text()


def ir_ref_den_v(w1, dilation, isa: Isa = AVX512) -> str:
    """IR of ``kernel(hs, Whs, r0, r1, nt, den, Wd)``: the second pass of the reference
    variant's weight sums, ``den = Σ_a w1[a]·hs(i + a·dilation)`` (a ascending, float64
    multiply then add, no contraction) for the ``isa.lanes``-column tiles at PAD of rows
    [r0, r1) into ``den`` (row stride Wd). ``hs`` points at image row 0 of a buffer with
    ``radius·dilation`` zero rows above and below (row stride Whs): a row outside the image
    adds ``w·0 = +0``, the same as skipping it (every partial sum is >= +0)."""
    ir = _IR(isa)
    N = isa.lanes
    VD, r = f"<{N} x double>", len(w1) // 2
    ir.raw("define void @kernel(ptr noalias %hs, i64 %Whs, i64 %r0, i64 %r1, i64 %nt, "
           "ptr noalias %den, i64 %Wd) #0 {", "entry:")
    _row_head(ir)
    hrows = [ir.row_ptr("%hs", "double", ir.e(f"add i64 %i, {a * dilation}"), "%Whs", PAD)
             for a in range(-r, r + 1)]
    drow = ir.row_ptr("%den", "double", "%i", "%Wd", PAD)
    _tile_head(ir, ())
    j = ir.e(f"mul i64 %t, {N}")
    acc = "zeroinitializer"
    for hp, w in zip(hrows, w1):
        h = ir.e(f"load {VD}, ptr {ir.e(f'getelementptr double, ptr {hp}, i64 {j}')}, align 8")
        wv = _const(N, "double", _f64(w))
        acc = ir.e(f"fadd {VD} {acc}, {ir.e(f'fmul {VD} {h}, {wv}')}")
    ir.raw(f"  store {VD} {acc}, ptr {ir.e(f'getelementptr double, ptr {drow}, i64 {j}')}, align 8")
    _close_loops(ir)
    return ir.text()


def ir_ref_gamma(offsets, isa: Isa = AVX512) -> str:
    """IR of ``kernel(R, D, Wg, r0, r1, nt, W, rowsR, rowsD, rowsN)``: the reference variant's
    gamma sums (``reference.gamma_rows_clamped``) on edge-replicated copies: ``R``/``D`` point
    at image pixel (0, 0) of maps padded by one replicated row / column on every side (row
    stride Wg; ``D`` the disparity with 0 for invalid, finite). For each row i in [r0, r1) and
    each pixel p of its ``nt`` tiles: over ``offsets`` (di, dj in {-1, 0, 1}, in this order)
    the float64 sums of ``|R(q) - R(p)|`` where not NaN (and their number) and of
    ``|D(q) - D(p)|`` (float32 differences widened exactly); then the row sums in column order
    (a scalar float64 chain over the lanes, lanes at columns >= W masked to +0, which adds
    nothing to sums >= +0) into ``rowsR[i]`` / ``rowsD[i]`` and the count into ``rowsN[i]``
    (float64 of an exact integer)."""
    ir = _IR(isa)
    VF, N = ir.VF, isa.lanes
    VD, VI, B = f"<{N} x double>", f"<{N} x i32>", f"<{N} x i1>"
    ir.raw("define void @kernel(ptr noalias %R, ptr noalias %D, i64 %Wg, i64 %r0, i64 %r1, i64 %nt, "
           "i64 %W, ptr noalias %rowsR, ptr noalias %rowsD, ptr noalias %rowsN) #0 {", "entry:")
    _row_head(ir)
    rows = sorted({a for a, _ in offsets} | {0})
    base = {}
    for a in rows:
        ia = ir.e(f"add i64 %i, {a}")
        base[a] = (ir.row_ptr("%R", "float", ia, "%Wg", 0), ir.row_ptr("%D", "float", ia, "%Wg", 0))
    wv = ir.e(f"shufflevector <{N} x i64> {ir.e(f'insertelement <{N} x i64> poison, i64 %W, i32 0')}, "
              f"<{N} x i64> poison, <{N} x i32> zeroinitializer")
    lanes = "<" + ", ".join(f"i64 {k}" for k in range(N)) + ">"
    _tile_head(ir, (("sumR", "double", "0.0"), ("sumD", "double", "0.0"), ("cnt", VI, "zeroinitializer")))
    j = ir.e(f"mul i64 %t, {N}")
    pr, pd = ir.load(base[0][0], j, 0), ir.load(base[0][1], j, 0)
    jv = ir.e(f"shufflevector <{N} x i64> {ir.e(f'insertelement <{N} x i64> poison, i64 {j}, i32 0')}, "
              f"<{N} x i64> poison, <{N} x i32> zeroinitializer")
    inside = ir.e(f"icmp slt <{N} x i64> {ir.e(f'add <{N} x i64> {jv}, {lanes}')}, {wv}")
    accR, accD, cnt = "zeroinitializer", "zeroinitializer", "%cnt"
    for a, b in offsets:
        dr = ir.e(f"fsub {VF} {ir.load(base[a][0], j, b)}, {pr}")
        dd = ir.e(f"fsub {VF} {ir.load(base[a][1], j, b)}, {pd}")
        ok = ir.e(f"and {B} {ir.e(f'fcmp ord {VF} {dr}, zeroinitializer')}, {inside}")
        xr = ir.e(f"fpext {VF} {ir.fabs(dr)} to {VD}")
        accR = ir.e(f"fadd {VD} {accR}, {ir.e(f'select {B} {ok}, {VD} {xr}, {VD} zeroinitializer')}")
        cnt = ir.e(f"add {VI} {cnt}, {ir.e(f'zext {B} {ok} to {VI}')}")
        accD = ir.e(f"fadd {VD} {accD}, {ir.e(f'fpext {VF} {ir.fabs(dd)} to {VD}')}")
    accD = ir.e(f"select {B} {inside}, {VD} {accD}, {VD} zeroinitializer")
    nxt = {"%NEXT_cnt": cnt}
    for name, acc in (("R", accR), ("D", accD)):
        tot = f"%sum{name}"
        for lane in range(N):
            tot = ir.e(f"fadd double {tot}, {ir.e(f'extractelement {VD} {acc}, i32 {lane}')}")
        nxt[f"%NEXT_sum{name}"] = tot
    tail = _IR(isa)
    tail.n = ir.n + 10_000
    n = "0"
    for lane in range(N):
        n = tail.e(f"add i32 {n}, {tail.e(f'extractelement {VI} %cnt, i32 {lane}')}")
    nf = tail.e(f"sitofp i32 {n} to double")
    tail.raw("  %pRi = getelementptr double, ptr %rowsR, i64 %i", "  %pDi = getelementptr double, ptr %rowsD, i64 %i",
             "  %pNi = getelementptr double, ptr %rowsN, i64 %i", "  store double %sumR, ptr %pRi, align 8",
             "  store double %sumD, ptr %pDi, align 8", f"  store double {nf}, ptr %pNi, align 8")
    _close_loops(ir, tail.lines)
    return ir.text(nxt)
