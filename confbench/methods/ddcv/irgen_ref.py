"""LLVM IR text of the reference variant's explicit-SIMD kernels (AVX-512; ``ddcv-ref``).

The maps are column-permuted (``runtime.ref_layout``: each residue class of the columns
modulo the dilation stored contiguously, NaN between the classes and around), so that a
horizontal step of one dilated tap is one column and the paper kernels' tile machinery
(:mod:`.irgen`) applies. Same exactness rules as there: IEEE-exact operations only, integer
against-weights, float64 weight sums in the reference's order; a tap outside the image meets
NaN (no vote, +0 to a weight sum).
"""
from __future__ import annotations

import struct

from .irgen import (_CMP, AVX512, PAD, _close_loops, _const, _IR, _map_rows, _rmw, _row_head,
                    _tile_head)


_REF_ARGS = ("ptr noalias %R, ptr noalias %D, i64 %Wp, i64 %r0, i64 %r1, i64 %nt, ptr noalias %buf, "
             "i64 %Wb, float %tdir, float %tjump, float %tstable, float %flat, float %jump")


def _ref_against(ir, pr, pd, qr, qd, th):
    """<16 x i1> against-vote of the reference variant (``dR = R(q) - R(p)``,
    ``dD = D(q) - D(p)``): ``dR > t_dir & dD < 0 | dR < -t_dir & dD > 0 | |dR| > t_jump &
    |dD| < flat | |dR| < t_stable & |dD| > jump``, as four masked-compare pairs (NaN: false)."""
    VF = ir.VF
    tdir, ntdir, tjump, tstable, flat, jump = th
    dr, dd = ir.e(f"fsub {VF} {qr}, {pr}"), ir.e(f"fsub {VF} {qd}, {pd}")
    adr, add = ir.fabs(dr), ir.fabs(dd)
    ones = _const(16, "i1", "true")

    def cmp(x, t, pred, mask):
        return ir.e(f"call <16 x i1> @llvm.x86.avx512.mask.cmp.ps.512({VF} {x}, {VF} {t}, "
                    f"i32 {_CMP[pred]}, <16 x i1> {mask}, i32 4)")

    c = [cmp(dd, "zeroinitializer", "olt", cmp(dr, tdir, "ogt", ones)),
         cmp(dd, "zeroinitializer", "ogt", cmp(dr, ntdir, "olt", ones)),
         cmp(add, flat, "olt", cmp(adr, tjump, "ogt", ones)),
         cmp(add, jump, "ogt", cmp(adr, tstable, "olt", ones))]
    return ir.e(f"or <16 x i1> {ir.e(f'or <16 x i1> {c[0]}, {c[1]}')}, {ir.e(f'or <16 x i1> {c[2]}, {c[3]}')}")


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
    ir.raw(f"define void @kernel({_REF_ARGS}) #0 {{", "entry:")
    sp = {x: ir.splat(x) for x in ("%tdir", "%tjump", "%tstable", "%flat", "%jump")}
    ntdir = ir.e(f"fneg {ir.VF} {sp['%tdir']}")
    th = (sp["%tdir"], ntdir, sp["%tjump"], sp["%tstable"], sp["%flat"], sp["%jump"])
    _row_head(ir)
    rows = sorted({a for a, _, _ in pairs} | {0})
    base = _map_rows(ir, rows)
    li = ir.e("sub i64 %i, %r0")
    bbase = {a: ir.row_ptr("%buf", "i32", ir.e(f"add i64 {li}, {a}"), "%Wb", PAD) for a in rows}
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
    return ir.text(decls="declare <16 x i1> @llvm.x86.avx512.mask.cmp.ps.512(<16 x float>, "
                         "<16 x float>, i32, <16 x i1>, i32)\n")


def ir_ref_den_h(w1) -> str:
    """IR of ``kernel(R, D, Wp, r0, r1, nt, hs, Whs)``: the first pass of the reference
    variant's weight sums on the column-permuted maps, ``hs = Σ_b w1[b]·valid(p + b)`` (b
    ascending, float64, valid = D and R not NaN; a tap outside the image meets NaN and adds
    +0, as skipping it) for the 16-pixel tiles of rows [r0, r1), into ``hs`` (row stride Whs,
    column PAD + j). ``w1``: the 2r+1 float64 tap weights (exact hex constants)."""
    ir = _IR(AVX512)
    ir.raw("define void @kernel(ptr noalias %R, ptr noalias %D, i64 %Wp, i64 %r0, i64 %r1, i64 %nt, "
           "ptr noalias %hs, i64 %Whs) #0 {", "entry:")
    _row_head(ir)
    base = _map_rows(ir, [0])
    hrow = ir.row_ptr("%hs", "double", "%i", "%Whs", PAD)
    _tile_head(ir, ())
    j = ir.e("mul i64 %t, 16")
    VD, r = "<16 x double>", len(w1) // 2
    acc = "zeroinitializer"
    for b, w in zip(range(-r, r + 1), w1):
        d, q = ir.load(base[0][1], j, b), ir.load(base[0][0], j, b)
        ok = ir.e(f"and <16 x i1> {ir.e(f'fcmp ord {ir.VF} {d}, {d}')}, {ir.e(f'fcmp ord {ir.VF} {q}, {q}')}")
        wv = _const(16, "double", "0x" + struct.pack(">d", float(w)).hex().upper())
        acc = ir.e(f"fadd {VD} {acc}, {ir.e(f'select <16 x i1> {ok}, {VD} {wv}, {VD} zeroinitializer')}")
    ir.raw(f"  store {VD} {acc}, ptr {ir.e(f'getelementptr double, ptr {hrow}, i64 {j}')}, align 8")
    _close_loops(ir)
    return ir.text()
