"""Networks against hand-derived numbers: parameter counts, graph matrices, gates, invariances, shapes."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf

from drpose.geometry.skeleton import FLIP_PERM, NUM_JOINTS
from drpose.models import build_predictor, build_refiner
from drpose.models.dcgct import PartitionGraphConv
from drpose.models.graph import (
    bone_adjacency,
    chebyshev_basis,
    distance_to,
    graph_conv,
    htnet_adjacency,
    stgcn_partitions,
    sym_normalize,
)
from drpose.models.htnet import LimbPooling, ModulatedGraphConv
from drpose.models.layers import DropPath, JointSelfAttention, sinusoidal_embedding
from drpose.models.sgct import ChebConv

CONF = Path(__file__).resolve().parents[2] / "conf"
PERM = list(FLIP_PERM)
PREDICTORS = ("dcgct", "htnet", "mlp")


def n_params(m: torch.nn.Module) -> int:
    return sum(p.numel() for p in m.parameters())


def refiner_inputs(b: int, seed: int = 0) -> tuple[torch.Tensor, ...]:
    g = torch.Generator().manual_seed(seed)
    y_t = torch.randn(b, NUM_JOINTS, 3, generator=g)
    y_bar = 0.3 * torch.randn(b, NUM_JOINTS, 3, generator=g)
    x = 0.5 * torch.randn(b, NUM_JOINTS, 2, generator=g)
    t = torch.randint(0, 1000, (b,), generator=g)
    return y_t, y_bar, x, t


# ----------------------------------------------------------------------------- parameter counts


# Martinez MLP by hand: Linear(34,1024) + BN, 2 stages x 2 x (Linear(1024,1024) + BN), Linear(1024, 16*3).
MLP_PARAMS = (34 * 1024 + 1024) + 2048 + 2 * 2 * (1024 * 1024 + 1024 + 2048) + (1024 * 48 + 48)
PRM_PARAMS = (102 * 1024 + 1024) + (1024 * 34 + 34)  # Linear(102,1024), Linear(1024,34)


@pytest.mark.parametrize("name, expected", [("dcgct", 2_069_827), ("htnet", 3_048_489), ("mlp", MLP_PARAMS)])
def test_predictor_parameter_counts(name: str, expected: int) -> None:
    assert n_params(build_predictor(name)) == expected  # docs/method.md#initial-predictors


def test_mlp_has_the_martinez_size() -> None:
    assert MLP_PARAMS == 4_293_680  # "about 4.3M parameters" (docs/method.md)


def test_refiner_parameter_counts() -> None:
    assert n_params(build_refiner("sgct_prm")) == 1_113_002  # docs/method.md#refiner
    assert n_params(build_refiner("sgct")) == 1_113_002 - PRM_PARAMS
    # The xyz gate has one more output per joint: Linear(1024, 51) instead of (1024, 34).
    assert n_params(build_refiner("sgct_prm", prm_gate="xyz")) == 1_113_002 + 17 * 1024 + 17
    # A window of T frames widens the 2D condition's ChebConv from 2 to 2T inputs: 3 x 2(T-1) x 96 more weights.
    assert n_params(build_refiner("sgct", window=27)) == 1_113_002 - PRM_PARAMS + 3 * 2 * 26 * 96


@pytest.mark.parametrize("group, counts", [
    ("predictor", {"dcgct": 2_069_827, "htnet": 3_048_489, "mlp": MLP_PARAMS}),
    ("refiner", {"sgct_prm": 1_113_002, "sgct": 1_113_002 - PRM_PARAMS}),
])
def test_configs_build_the_documented_models(group: str, counts: dict[str, int]) -> None:
    build = build_predictor if group == "predictor" else build_refiner
    for name, expected in counts.items():
        cfg = OmegaConf.to_container(OmegaConf.load(CONF / group / f"{name}.yaml"))
        assert cfg["name"] == name
        kwargs = {k: v for k, v in cfg.items() if k not in ("name", "condition")}  # the rest: arguments
        assert n_params(build(name, **kwargs)) == expected
    assert OmegaConf.to_container(OmegaConf.load(CONF / "refiner" / "none.yaml")) == {"name": "none"}


# ----------------------------------------------------------------------------- graph matrices


def test_chebyshev_basis_on_a_three_node_path() -> None:
    path = torch.tensor([[0, 1, 0], [1, 0, 1], [0, 1, 0]], dtype=torch.float64)
    # L = I - D^-1 (A + I): the rows of A + I are divided by 2, 3, 2.
    lap = torch.tensor([[1 / 2, -1 / 2, 0], [-1 / 3, 2 / 3, -1 / 3], [0, -1 / 2, 1 / 2]], dtype=torch.float64)
    # T2 = 2 L^2 - I, L^2 worked out by hand: rows (5/12, -7/12, 1/6), (-7/18, 7/9, -7/18), (1/6, -7/12, 5/12).
    t2 = torch.tensor([[-1 / 6, -7 / 6, 1 / 3], [-7 / 9, 5 / 9, -7 / 9], [1 / 3, -7 / 6, -1 / 6]], dtype=torch.float64)
    basis = chebyshev_basis(path, order=2)
    assert basis.shape == (3, 3, 3)
    torch.testing.assert_close(basis[0], torch.eye(3, dtype=torch.float64))
    torch.testing.assert_close(basis[1], lap)
    torch.testing.assert_close(basis[2], t2)


def test_skeleton_chebyshev_rows() -> None:
    basis = chebyshev_basis(bone_adjacency())
    # L's rows sum to 0 (I minus a row-stochastic matrix), so T2 = 2L^2 - I has rows summing to -1.
    torch.testing.assert_close(basis[1].sum(-1), torch.zeros(NUM_JOINTS, dtype=torch.float64))
    torch.testing.assert_close(basis[2].sum(-1), -torch.ones(NUM_JOINTS, dtype=torch.float64))


def test_bone_adjacency_symmetry_and_degrees() -> None:
    adj = bone_adjacency()
    assert torch.equal(adj, adj.T) and torch.all(torch.diagonal(adj) == 0)
    assert adj.sum() == 2 * 16  # 16 bones
    # Hip: RHip, LHip, Spine; Thorax: Spine, Neck, LShoulder, RShoulder; five leaves (feet, head, wrists).
    degrees = [3, 2, 2, 1, 2, 2, 1, 2, 4, 2, 1, 2, 2, 1, 2, 2, 1]
    assert adj.sum(-1).tolist() == degrees


def test_distance_to_spine() -> None:
    # DC-GCT's table of hops from the spine (joint 7).
    assert distance_to(7).tolist() == [1, 2, 3, 4, 2, 3, 4, 0, 1, 2, 3, 2, 3, 4, 2, 3, 4]


def test_stgcn_partitions_by_hand() -> None:
    self_p, towards, away, sym = stgcn_partitions()
    # Hip (joint 0): self + RHip, LHip, Spine -> degree 4; RHip and LHip are farther from the spine.
    assert self_p[0, 0] == 0.25 and towards[0, 1] == towards[0, 4] == 0.25 and away[0, 7] == 0.25
    assert towards[0].sum() == 0.5 and sym[0].sum() == 0
    # RHip (joint 1): self + Hip, RKnee + its partner LHip -> degree 4.
    assert self_p[1, 1] == 0.25 and away[1, 0] == 0.25 and towards[1, 2] == 0.25 and sym[1, 4] == 0.25
    # Thorax (joint 8): self + Spine, Neck, LShoulder, RShoulder -> degree 5, no partner.
    assert self_p[8, 8] == 0.2 and away[8, 7] == 0.2 and towards[8, [9, 11, 14]].tolist() == [0.2] * 3
    torch.testing.assert_close(stgcn_partitions().sum((0, 2)), torch.ones(NUM_JOINTS, dtype=torch.float64))


def test_htnet_adjacency_by_hand() -> None:
    adj = htnet_adjacency()
    assert torch.all(torch.diagonal(adj) == 1)
    assert adj[0, [1, 4, 7]].tolist() == [1 / 3] * 3  # the hip has 3 neighbours
    torch.testing.assert_close(adj.sum(-1), torch.full((NUM_JOINTS,), 2.0, dtype=torch.float64))
    assert adj[3, 2] == 1 and adj[8, [7, 9, 11, 14]].tolist() == [0.25] * 4


def test_graph_matrices_are_invariant_under_the_flip_permutation() -> None:
    for m in (bone_adjacency(), htnet_adjacency(), *chebyshev_basis(bone_adjacency()), *stgcn_partitions()):
        assert torch.equal(m[PERM][:, PERM], m)


def test_sym_normalize_commutes_with_joint_permutations() -> None:
    a = torch.rand(NUM_JOINTS, NUM_JOINTS, dtype=torch.float64) + 0.1
    torch.testing.assert_close(sym_normalize(a[PERM][:, PERM]), sym_normalize(a)[PERM][:, PERM])
    # By hand on 2 nodes: column sums (3, 3) -> every entry divided by 3 (eps aside).
    two = torch.tensor([[1.0, 2.0], [2.0, 1.0]], dtype=torch.float64)
    torch.testing.assert_close(sym_normalize(two, eps=0.0), two / 3)


@pytest.mark.parametrize("cin, cout", [(6, 16), (16, 3)])  # both code paths (mix first / project first)
def test_graph_conv_matches_the_sum_of_terms(cin: int, cout: int) -> None:
    g = torch.Generator().manual_seed(1)
    basis = torch.randn(3, NUM_JOINTS, NUM_JOINTS, generator=g, dtype=torch.float64)
    weight = torch.randn(3, cin, cout, generator=g, dtype=torch.float64)
    x = torch.randn(5, NUM_JOINTS, cin, generator=g, dtype=torch.float64)  # batch-major reference
    expected = sum(basis[k] @ x @ weight[k] for k in range(3))  # (5, J, cout)
    got = graph_conv(x.transpose(0, 1).contiguous(), basis, weight).transpose(0, 1)
    torch.testing.assert_close(got, expected)


@pytest.mark.parametrize("cin, cout", [(6, 16), (16, 3)])
def test_cheb_conv_matches_the_sum_of_terms(cin: int, cout: int) -> None:
    torch.manual_seed(0)
    conv = ChebConv(cin, cout)
    with torch.no_grad():
        conv.bias.normal_()
    x = torch.randn(4, NUM_JOINTS, cin)
    basis = chebyshev_basis(bone_adjacency()).float()
    expected = sum(basis[k] @ x @ conv.weight[k] for k in range(3)) + conv.bias  # sum_k T_k X W_k + b
    torch.testing.assert_close(conv(x.transpose(0, 1)).transpose(0, 1), expected)


def test_partition_conv_bias_reaches_joints_through_the_partitions() -> None:
    conv = PartitionGraphConv(4, 2)
    with torch.no_grad():
        conv.weight.zero_()
        conv.bias.copy_(torch.tensor([[1.0, 0.0], [0.0, 1.0], [10.0, 0.0], [0.0, 100.0]]))
    out = conv(torch.randn(NUM_JOINTS, 3, 4))
    # Hip: self 1/4, towards 1/4 + 1/4, away 1/4, no partner -> (1/4 + 10/4, 2/4).
    torch.testing.assert_close(out[0, 0], torch.tensor([0.25 + 2.5, 0.5]))
    # RHip: self, away, towards 1/4 each, partner 1/4 -> (1/4 + 10/4, 1/4 + 100/4).
    torch.testing.assert_close(out[1, 2], torch.tensor([2.75, 25.25]))


def test_graph_convs_are_equivariant_to_the_flip_permutation() -> None:
    torch.manual_seed(0)
    x = torch.randn(NUM_JOINTS, 4, 8)
    for conv in (ChebConv(8, 6), PartitionGraphConv(8, 6)):
        torch.testing.assert_close(conv(x[PERM]), conv(x)[PERM])


# ----------------------------------------------------------------------------- layers


def test_sinusoidal_embedding_by_hand() -> None:
    # dim 4: frequencies 10000^(-0/1) = 1 and 10000^(-1/1) = 1e-4.
    emb = sinusoidal_embedding(torch.tensor([0, 1]), 4)
    expected = torch.tensor([[0, 0, 1, 1], [math.sin(1), math.sin(1e-4), math.cos(1), math.cos(1e-4)]])
    torch.testing.assert_close(emb, expected.float())


def test_attention_matches_softmax_formula() -> None:
    torch.manual_seed(0)
    attn = JointSelfAttention(8, 2).eval()
    x = torch.randn(NUM_JOINTS, 3, 8)
    q, k, v = attn.qkv(x.transpose(0, 1)).view(3, NUM_JOINTS, 3, 2, 4).permute(2, 0, 3, 1, 4)  # (B, H, J, d)
    heads = torch.softmax(q @ k.transpose(-1, -2) / 2.0, -1) @ v  # sqrt(d) = 2
    expected = attn.proj(heads.transpose(1, 2).reshape(3, NUM_JOINTS, 8)).transpose(0, 1)
    torch.testing.assert_close(attn(x), expected)


def test_drop_path_drops_whole_samples() -> None:
    torch.manual_seed(0)
    dp = DropPath(0.5)
    x = torch.ones(NUM_JOINTS, 200, 4)
    assert torch.equal(dp.eval()(x), x)
    y = dp.train()(x)
    per_sample = y.transpose(0, 1).reshape(200, -1)
    assert set(per_sample.unique().tolist()) <= {0.0, 2.0}
    assert torch.all(per_sample.min(1).values == per_sample.max(1).values)  # all or nothing per sample
    with pytest.raises(ValueError, match=r"DropPath: p must be in \[0, 1\), got 1.5"):
        DropPath(1.5)


def test_modulated_graph_conv_formula() -> None:
    torch.manual_seed(0)
    conv = ModulatedGraphConv(5, 7)
    x = torch.randn(3, NUM_JOINTS, 5)
    adj = htnet_adjacency().float() + conv.adj_offset
    adj = (adj + adj.T) / 2
    eye = torch.eye(NUM_JOINTS)
    h0, h1 = x @ conv.weight[0], x @ conv.weight[1]
    expected = (adj * eye) @ (conv.modulation * h0) + (adj * (1 - eye)) @ (conv.modulation * h1) + conv.bias
    torch.testing.assert_close(conv(x.transpose(0, 1).contiguous()).transpose(0, 1), expected)


def test_limb_pooling_writes_each_limb_onto_its_own_distal_joints() -> None:
    torch.manual_seed(0)
    pool = LimbPooling(8, 16, span=3, drop=0.0, drop_path=0.0).eval()
    x = torch.randn(NUM_JOINTS, 2, 8)
    base = pool(x)
    norm = pool.norm(x)
    untouched = [j for j in range(NUM_JOINTS) if j not in (2, 3, 5, 6, 12, 13, 15, 16)]
    torch.testing.assert_close(base[untouched], norm[untouched])  # the normalised input elsewhere
    assert torch.equal(base[12], base[13]) and torch.equal(base[15], base[16])
    bumped = x.clone()
    bumped[11, :, 0] += 1.0  # one channel of the left shoulder moves: only the left arm's distal joints (12, 13) change
    changed = (pool(bumped) - base).abs().amax((1, 2)) > 1e-6
    assert torch.nonzero(changed).flatten().tolist() == [11, 12, 13]


# ----------------------------------------------------------------------------- predictors


@pytest.mark.parametrize("name", PREDICTORS)
@pytest.mark.parametrize("b", [1, 3])
def test_predictor_shapes_and_zero_root(name: str, b: int) -> None:
    torch.manual_seed(0)
    model = build_predictor(name).eval()
    x = 0.5 * torch.randn(b, NUM_JOINTS, 2)
    out = model(x)
    assert out.shape == (b, NUM_JOINTS, 3) and out.dtype == torch.float32
    assert torch.all(out[:, 0] == 0) and torch.all(out[:, 1:].abs().sum(-1) > 0)
    assert torch.isfinite(out).all()
    torch.testing.assert_close(model(x), out, rtol=0, atol=0)  # deterministic in eval mode
    train_out = model.train()(0.5 * torch.randn(3, NUM_JOINTS, 2))
    assert train_out.shape == (3, NUM_JOINTS, 3) and torch.all(train_out[:, 0] == 0)


@pytest.mark.parametrize("name", PREDICTORS)
def test_predictor_gradients_reach_every_parameter(name: str) -> None:
    torch.manual_seed(0)
    model = build_predictor(name, dropout=0.0) if name == "mlp" else build_predictor(name)
    model(0.5 * torch.randn(8, NUM_JOINTS, 2)).square().sum().backward()
    missing = [n for n, p in model.named_parameters() if p.grad is None or not torch.any(p.grad != 0)]
    assert missing == []


@pytest.mark.parametrize("name", PREDICTORS)
def test_predictor_chunked_inference_matches_one_pass(name: str) -> None:
    torch.manual_seed(0)
    model = build_predictor(name, inference_chunk=4).eval()
    x = 0.5 * torch.randn(10, NUM_JOINTS, 2)
    with torch.no_grad():
        chunked = model(x)
        model.inference_chunk = 100
        torch.testing.assert_close(chunked, model(x), rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("name", PREDICTORS)
def test_predictor_rejects_bad_input(name: str) -> None:
    model = build_predictor(name)
    with pytest.raises(ValueError, match=r"x expected shape \(B, 17, 2\), got \(4, 16, 2\)"):
        model(torch.zeros(4, 16, 2))


def test_predictor_rejects_bad_arguments() -> None:
    with pytest.raises(ValueError, match="DCGCT: drop_path must be"):
        build_predictor("dcgct", drop_path=[0.1])
    with pytest.raises(ValueError, match="HTNet: inference_chunk must be >= 1, got 0"):
        build_predictor("htnet", inference_chunk=0)


# ----------------------------------------------------------------------------- refiner


@pytest.mark.parametrize("name", ["sgct_prm", "sgct"])
@pytest.mark.parametrize("b", [1, 3])
def test_refiner_shapes_and_determinism(name: str, b: int) -> None:
    torch.manual_seed(0)
    model = build_refiner(name).eval()
    inputs = refiner_inputs(b)
    out = model(*inputs)
    assert out.shape == (b, NUM_JOINTS, 3) and torch.isfinite(out).all()
    torch.testing.assert_close(model(*inputs), out, rtol=0, atol=0)
    assert not torch.allclose(model(*inputs[:3], (inputs[3] + 500) % 1000), out)  # t conditions the output


def _force_gate(model: torch.nn.Module, logit: float) -> None:
    last = model.prm[-2]  # Linear(1024, 17 * gated) before the Sigmoid
    with torch.no_grad():
        last.weight.zero_()
        last.bias.fill_(logit)


def test_prm_gate_limits() -> None:
    torch.manual_seed(0)
    model = build_refiner("sgct_prm").eval()
    inputs = refiner_inputs(4)
    y_bar = inputs[1]
    y_mid = model.intermediate(*inputs)
    _force_gate(model, 50.0)  # sigmoid(50) == 1 in float32
    torch.testing.assert_close(model(*inputs), y_mid)
    _force_gate(model, -50.0)  # gate 0: x, y from y_bar, z stays the SGCT's
    out = model(*inputs)
    torch.testing.assert_close(out[..., :2], y_bar[..., :2])
    torch.testing.assert_close(out[..., 2], y_mid[..., 2])
    _force_gate(model, 0.0)  # gate 1/2: the midpoint in x and y
    torch.testing.assert_close(model(*inputs)[..., :2], (y_mid[..., :2] + y_bar[..., :2]) / 2)


def test_prm_xyz_gate_covers_depth() -> None:
    torch.manual_seed(0)
    model = build_refiner("sgct_prm", prm_gate="xyz").eval()
    inputs = refiner_inputs(3)
    _force_gate(model, -50.0)
    torch.testing.assert_close(model(*inputs), inputs[1])  # every coordinate from y_bar
    with pytest.raises(ValueError, match=r"prm_gate must be one of \('xy', 'xyz'\), got 'z'"):
        build_refiner("sgct_prm", prm_gate="z")


def test_sgct_refiner_is_the_intermediate_pose() -> None:
    torch.manual_seed(0)
    full = build_refiner("sgct_prm").eval()
    bare = build_refiner("sgct").eval()
    state = {k: v for k, v in full.state_dict().items() if not k.startswith("prm.")}
    bare.load_state_dict(state)
    inputs = refiner_inputs(3)
    torch.testing.assert_close(bare(*inputs), full.intermediate(*inputs))


@pytest.mark.parametrize("gate", ["xy", "xyz"])
def test_refiner_gradients_reach_every_parameter(gate: str) -> None:
    torch.manual_seed(0)
    model = build_refiner("sgct_prm", prm_gate=gate).train()
    model(*refiner_inputs(8)).square().sum().backward()
    missing = [n for n, p in model.named_parameters() if p.grad is None or not torch.any(p.grad != 0)]
    assert missing == []


def test_refiner_chunked_inference_matches_one_pass() -> None:
    torch.manual_seed(0)
    model = build_refiner("sgct_prm", inference_chunk=3).eval()
    inputs = refiner_inputs(10)
    with torch.inference_mode():
        chunked = model(*inputs)
        model.inference_chunk = 100
        torch.testing.assert_close(chunked, model(*inputs), rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("chunk", [4, 7, 256])
def test_grouped_condition_equals_per_row_condition(chunk: int) -> None:
    """group=G conditions each G consecutive rows on one x, t: the same as repeating them per row."""
    torch.manual_seed(0)
    model = build_refiner("sgct_prm", inference_chunk=chunk).eval()
    y_t, y_bar, _, _ = refiner_inputs(12)
    _, _, x, t = refiner_inputs(4)
    with torch.inference_mode():
        grouped = model(y_t, y_bar, x, t, group=3)
        per_row = model(y_t, y_bar, x.repeat_interleave(3, 0), t.repeat_interleave(3))
        swapped = model(y_t, y_bar, x.repeat(3, 1, 1), t.repeat(3))  # other rows' conditions
    torch.testing.assert_close(grouped, per_row, rtol=1e-5, atol=1e-5)
    assert not torch.allclose(grouped, swapped, atol=1e-3)
    with pytest.raises(ValueError, match=r"group must be an int >= 1 that divides B = 12, got 5"):
        model(y_t, y_bar, x, t, group=5)
    with pytest.raises(ValueError, match=r"x expected shape \(4, 17, 2\) \(B / group = 12 / 3\), got \(3, 17, 2\)"):
        model(y_t, y_bar, x[:3], t, group=3)


def test_refiner_rejects_bad_input() -> None:
    model = build_refiner("sgct_prm")
    y_t, y_bar, x, t = refiner_inputs(2)
    with pytest.raises(ValueError, match=r"y_t expected shape \(B, 17, 3\), got \(2, 17, 2\)"):
        model(y_t[..., :2], y_bar, x, t)
    with pytest.raises(ValueError, match=r"x expected shape \(2, 17, 2\) \(B = 2 from y_t\), got \(3, 17, 2\)"):
        model(y_t, y_bar, torch.zeros(3, 17, 2), t)
    with pytest.raises(ValueError, match=r"t expected shape \(2,\) \(B = 2 from y_t\), got \(2, 1\)"):
        model(y_t, y_bar, x, t[:, None])


@pytest.mark.parametrize("causal", [False, True])
def test_window_refiner_with_only_its_own_frame_weighted_is_the_single_frame_refiner(causal: bool) -> None:
    """refiner.window=5: the condition's weights of the frames other than the refined one (the centre, causal
    the last) set to zero give exactly the single-frame SGCT with the own frame's weights; weights on the
    other frames make them count."""
    torch.manual_seed(0)
    single = build_refiner("sgct_prm", dim=32, num_layers=2).eval()
    windowed = build_refiner("sgct_prm", dim=32, num_layers=2, window=5, causal=causal).eval()
    own = 4 if causal else 2
    state = single.state_dict()
    w = torch.zeros(3, 2 * 5, 32)  # (K + 1, 2T, C): frame t's (x, y) at inputs 2t, 2t + 1
    w[:, 2 * own : 2 * own + 2] = state["cond_conv.weight"]
    windowed.load_state_dict({**state, "cond_conv.weight": w})
    y_t, y_bar, x, t = refiner_inputs(6)
    window = 0.5 * torch.randn(6, 5, NUM_JOINTS, 2)
    window[:, own] = x
    with torch.no_grad():
        torch.testing.assert_close(windowed(y_t, y_bar, window, t), single(y_t, y_bar, x, t), rtol=0, atol=1e-6)
        other = window.clone()
        other[:, (own + 1) % 5] += 0.3
        torch.testing.assert_close(windowed(y_t, y_bar, other, t), single(y_t, y_bar, x, t), rtol=0, atol=1e-6)
        windowed.cond_conv.weight.normal_()
        assert not torch.allclose(windowed(y_t, y_bar, other, t), windowed(y_t, y_bar, window, t))
    assert windowed.reads_window and not single.reads_window


def test_window_refiner_rejects_a_single_frame_and_even_windows() -> None:
    model = build_refiner("sgct", dim=16, num_layers=1, window=3)
    y_t, y_bar, x, t = refiner_inputs(2)
    with pytest.raises(ValueError, match=r"x expected shape \(2, 3, 17, 2\) \(B = 2 from y_t\), got \(2, 17, 2\)"):
        model(y_t, y_bar, x, t)
    with pytest.raises(ValueError, match="window must be a positive odd number of frames, got 4"):
        build_refiner("sgct", window=4)


@pytest.mark.slow
def test_refiner_inference_on_120k_rows() -> None:
    model = build_refiner("sgct_prm").eval()
    inputs = refiner_inputs(120_000)
    with torch.inference_mode():
        out = model(*inputs)  # slices of inference_chunk rows: bounded memory
    assert out.shape == (120_000, NUM_JOINTS, 3) and torch.isfinite(out).all()
    with torch.inference_mode():
        torch.testing.assert_close(out[-5:], model(*(a[-5:] for a in inputs)), rtol=1e-5, atol=1e-6)


def test_models_run_under_bf16_autocast() -> None:
    torch.manual_seed(0)
    inputs = refiner_inputs(4)
    models = [(build_predictor(n), inputs[2:3]) for n in PREDICTORS]
    models += [(build_refiner(n, **kw), inputs) for n, kw in (("sgct_prm", {}), ("sgct_prm", {"prm_gate": "xyz"}),
                                                              ("sgct", {}))]
    for model, args in models:
        with torch.autocast("cpu", dtype=torch.bfloat16):
            out = model.train()(*args)
        assert out.shape == (4, NUM_JOINTS, 3) and torch.isfinite(out).all()
        out.float().sum().backward()


# ----------------------------------------------------------------------------- CUDA


@pytest.mark.cuda
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_models_run_on_cuda() -> None:
    torch.manual_seed(0)
    x = 0.5 * torch.randn(5, NUM_JOINTS, 2)
    for name in PREDICTORS:
        model = build_predictor(name).eval()
        expected = model(x)
        got = model.cuda()(x.cuda())
        assert got.device.type == "cuda" and torch.all(got[:, 0] == 0)
        torch.testing.assert_close(got.cpu(), expected, rtol=1e-3, atol=1e-4)
    for name in ("sgct_prm", "sgct"):
        model = build_refiner(name).eval()
        inputs = refiner_inputs(5)
        expected = model(*inputs)
        got = model.cuda()(*(a.cuda() for a in inputs))
        torch.testing.assert_close(got.cpu(), expected, rtol=1e-3, atol=1e-4)
        model.train()(*(a.cuda() for a in inputs)).sum().backward()  # training step on the GPU too
