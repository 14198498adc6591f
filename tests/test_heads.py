"""The masked error buffer and the Ret-S / Ret-C heads."""

from __future__ import annotations

import dataclasses
import inspect

import pytest
import torch
from hydra.utils import get_class

from retrospect.config.registry import config_modules
from retrospect.errors import ConfigValueError
from retrospect.heads.base import SYSTEM_SHAPES, build_head
from retrospect.heads.buffer import ENTRY_FEATURES, ErrorBuffer, measured_mask
from retrospect.heads.ret_c import RetC, RetCConfig
from retrospect.heads.ret_s import RetSConfig

S, R, K, F, B = 3, 6, 5, 12, 4


def both_heads(**options) -> tuple:
    """Ret-S and Ret-C as the system builds them: from their configs, with the shapes it owns."""
    return tuple(build_head(dataclasses.asdict(config(**options)), future_len=F, buffer_size=B, num_modes=K)
                 for config in (RetSConfig, RetCConfig))  # fmt: skip


def takes_its_config(cls) -> bool:
    """Whether a head is built from its config and the system's shapes alone:
    ``__init__(self, config=None, /, *, <some of SYSTEM_SHAPES>, **options)``."""
    params = list(inspect.signature(cls.__init__).parameters.values())
    kinds = [(p.name, p.kind) for p in params]
    shapes = kinds[2:-1]
    return (kinds[:2] == [("self", inspect.Parameter.POSITIONAL_ONLY), ("config", inspect.Parameter.POSITIONAL_ONLY)]
            and kinds[-1] == ("options", inspect.Parameter.VAR_KEYWORD)
            and all(name in SYSTEM_SHAPES and kind == inspect.Parameter.KEYWORD_ONLY for name, kind in shapes))  # fmt: skip


@pytest.mark.parametrize("name", sorted(n for n, module in config_modules("head").items() if module.CONFIG._target_))
def test_a_head_takes_its_config_and_declares_no_option_itself(name):
    schema = config_modules("head")[name].CONFIG  # the schema Hydra checks, the one the head is built from
    assert get_class(schema._target_).Config is schema and takes_its_config(get_class(schema._target_))


def test_config_and_keywords_build_the_same_head():
    torch.manual_seed(0)
    by_keywords = RetC(future_len=F, dim=16, num_layers=2)
    torch.manual_seed(0)
    by_config = RetC(RetCConfig(dim=16, num_layers=2), future_len=F)
    assert by_config.config == by_keywords.config
    assert all(torch.equal(v, by_config.state_dict()[k]) for k, v in by_keywords.state_dict().items())
    with pytest.raises(ConfigValueError, match=r"head\.dimm is not an option of RetCConfig"):
        build_head({"_target_": "retrospect.heads.ret_c.RetC", "dimm": 16}, future_len=F)


def random_transforms(s: int, r: int) -> torch.Tensor:
    """Consistent relative SE(2) transforms of random poses: T[i, j] = inv(M_i) @ M_j."""
    g = torch.Generator().manual_seed(0)
    xy = torch.randn(s, r, 2, generator=g) * 5
    yaw = torch.rand(s, r, generator=g) * 2 - 1
    m = torch.zeros(s, r, 3, 3)
    m[..., 0, 0], m[..., 0, 1], m[..., 0, 2] = yaw.cos(), -yaw.sin(), xy[..., 0]
    m[..., 1, 0], m[..., 1, 1], m[..., 1, 2] = yaw.sin(), yaw.cos(), xy[..., 1]
    m[..., 2, 2] = 1
    return torch.einsum("siab,sjbc->sijac", torch.linalg.inv(m), m)


def filled_buffer(truths: torch.Tensor, preds: torch.Tensor, stride: int = 1) -> ErrorBuffer:
    buf = ErrorBuffer(B, random_transforms(S, R), stride)
    for r in range(R):
        buf.push(preds[:, r], truths[:, r], torch.ones(S, F, dtype=torch.bool))
    return buf


def test_measured_mask_counts_points_in_stride_units():
    m = measured_mask(12, 4, 1)
    assert m.sum(-1).tolist() == [1, 2, 3, 4]
    m5 = measured_mask(30, 7, 5)
    assert m5.sum(-1).tolist() == [5, 10, 15, 20, 25, 30, 30]


@pytest.mark.parametrize("stride", [1, 2])
def test_unmeasured_ground_truth_never_reaches_a_head(stride):
    g = torch.Generator().manual_seed(1)
    truths, preds = torch.randn(S, R, F, 2, generator=g), torch.randn(S, R, F, 2, generator=g)
    heads = both_heads(dim=32)
    for h in heads:  # non-zero output layers so that any leak would show
        torch.nn.init.normal_(h.out.weight)
    loc = torch.randn(S, K, F, 2, generator=g)
    for step in range(1, R):
        base_view = filled_buffer(truths, preds, stride).view(step)
        tampered = truths.clone()
        for q in range(step):  # step q's future points not yet measured at `step`
            tampered[:, q, (step - q) * stride :] += 100.0
        tampered[:, step:] += 100.0  # and everything of the current and later steps
        view = filled_buffer(tampered, preds, stride).view(step)
        torch.testing.assert_close(view.features, base_view.features)
        for h in heads:
            torch.testing.assert_close(h(loc, view), h(loc, base_view))
        # while a measured point does reach it
        leak = truths.clone()
        leak[:, step - 1, 0] += 100.0
        assert not torch.allclose(filled_buffer(leak, preds, stride).view(step).features, base_view.features)


def test_buffer_entries_are_in_the_current_frame():
    truths = torch.zeros(S, R, F, 2)
    truths[..., 0] = torch.arange(1, F + 1).float()  # driving along +x in each step's own frame
    buf = filled_buffer(truths, truths.clone())
    view = buf.view(3)
    entry = view.features[:, 0]  # step 2 seen from step 3
    moved = torch.einsum("sab,sfb->sfa", buf.transforms[:, 3, 2, :2, :2], truths[:, 2]) + buf.transforms[
        :, 3, 2, None, :2, 2
    ]
    torch.testing.assert_close(entry[:, 0, 2:4], moved[:, 0])
    assert (entry[:, 1:] == 0).all()  # only the first point was measured one step later
    assert (entry[:, 0, 4:7] == 0).all() and (entry[:, 0, 7] == 1).all()  # perfect prediction, measured flag


def test_empty_buffer_gives_finite_outputs_and_gradients():
    view = ErrorBuffer.empty_view(S, B, F)
    assert view.features.shape == (S, B, F, len(ENTRY_FEATURES)) and not view.present.any()
    loc = torch.randn(S, K, F, 2, requires_grad=True)
    for h in both_heads():
        torch.nn.init.normal_(h.out.weight)
        out = h(loc, view)
        assert out.shape == (S, K, F, 2) and torch.isfinite(out).all()
        out.sum().backward()
        assert all(torch.isfinite(p.grad).all() for p in h.parameters() if p.grad is not None)


def test_head_output_shapes_and_zero_init():
    g = torch.Generator().manual_seed(2)
    view = filled_buffer(torch.randn(S, R, F, 2, generator=g), torch.randn(S, R, F, 2, generator=g)).view(R - 1)
    loc = torch.randn(S, K, F, 2, generator=g)
    rs, rc = both_heads()
    assert rs(loc, view).shape == rc(loc, view).shape == (S, K, F, 2)
    # zero-initialised output layers: training starts from the baseline's prediction
    assert rs(loc, view).abs().max() == 0 and rc(loc, view).abs().max() == 0
    # Ret-S ignores the current prediction; Ret-C depends on it
    torch.nn.init.normal_(rs.out.weight)
    torch.nn.init.normal_(rc.out.weight)
    torch.testing.assert_close(rs(loc, view), rs(loc + 1.0, view))
    assert not torch.allclose(rc(loc, view), rc(loc + 1.0, view))
    # Ret-S gives every mode the same offset; Ret-C one per mode
    assert torch.allclose(rs(loc, view)[:, 0], rs(loc, view)[:, 1])
    assert not torch.allclose(rc(loc, view)[:, 0], rc(loc, view)[:, 1])
