"""Tests of the grasp network package: patches and angle bins, learning, policy, checkpoints, speed."""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from collections.abc import Iterator

import numpy as np
import pytest
import torch
from safetensors.torch import save as save_tensors
from torch import nn

from adversaries.learned import ADVERSARY_CONFIG, build_adversary_net
from backends.world.camera import TopDownCamera
from grasp_net.checkpoint import (
    CheckpointError,
    CheckpointInfo,
    load_checkpoint,
    package_version,
    save_checkpoint,
    sidecar_path,
)
from grasp_net.model import (
    ARCHITECTURE,
    DECISION_BUDGET_MS,
    GRASP_CONFIG,
    build_grasp_net,
    score_patches,
    time_decision_runs,
)
from grasp_net.patches import (
    DILATE_PX,
    N_ANGLE_BINS,
    N_PATCHES,
    NET_INPUT_PX,
    AngleBinError,
    angle_to_bin,
    bin_to_angle,
    crop_patches,
    dilate_mask,
    extract_patch_set,
    object_mask_from_image,
    patch_around,
    patch_centre_to_table,
    sample_patch_centres,
    table_to_patch_centre,
)
from grasp_net.policy import SESSION_SCHEDULE, SESSION_TOP_K, EpsilonSchedule, GraspPolicy, choose_from_scores
from grasp_net.train import (
    TrainingError,
    TrainingRecord,
    grasp_record,
    grasp_target,
    make_optimizer,
    mean_loss,
    update,
)

TABLE_RGB = (200, 190, 170)


@pytest.fixture
def one_thread() -> Iterator[None]:
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


def scene_with_object(size: int = 224) -> tuple[np.ndarray, np.ndarray]:
    """A table-coloured image with a blue ellipse off centre, and the ellipse's mask."""
    rows, cols = np.mgrid[:size, :size]
    mask = ((rows - 80) / 14.0) ** 2 + ((cols - 140) / 30.0) ** 2 <= 1.0
    image = np.empty((size, size, 3), dtype=np.uint8)
    image[:] = TABLE_RGB
    image[mask] = (30, 60, 150)
    return image, mask


# (d) angle bins -------------------------------------------------------------------------------


def test_bin_to_angle_is_the_bin_centre_and_round_trips() -> None:
    for angle_bin in range(N_ANGLE_BINS):
        theta = bin_to_angle(angle_bin)
        assert theta == pytest.approx(math.radians(5 + 10 * angle_bin))
        assert 0.0 <= theta < math.pi
        assert angle_to_bin(theta) == angle_bin


def test_angle_to_bin_edges_and_half_turn_symmetry() -> None:
    assert angle_to_bin(0.0) == 0
    assert angle_to_bin(math.radians(10.0) + 1e-9) == 1
    assert angle_to_bin(math.radians(10.0) - 1e-9) == 0
    assert angle_to_bin(math.pi - 1e-12) == 17
    # A parallel gripper turned by half a turn is the same grasp.
    assert angle_to_bin(math.pi) == 0
    assert angle_to_bin(math.radians(95.0) + math.pi) == 9
    assert angle_to_bin(-math.radians(5.0)) == 17


@pytest.mark.parametrize("bad_bin", [18, -1, 100])
def test_bin_outside_range_is_refused(bad_bin: int) -> None:
    with pytest.raises(AngleBinError, match=rf"^angle bin {bad_bin} is outside the valid range 0\.\.17$"):
        bin_to_angle(bad_bin)


@pytest.mark.parametrize("bad_bin", [float("nan"), 3.0, True])
def test_non_integer_bin_is_refused(bad_bin: object) -> None:
    with pytest.raises(AngleBinError, match=r"an integer in 0\.\.17"):
        bin_to_angle(bad_bin)  # type: ignore[arg-type]


@pytest.mark.parametrize("bad_angle", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_angle_is_refused(bad_angle: float) -> None:
    with pytest.raises(AngleBinError, match="finite number of radians"):
        angle_to_bin(bad_angle)


def test_angle_bin_error_is_a_value_error() -> None:
    assert issubclass(AngleBinError, ValueError)


# (e) patches ----------------------------------------------------------------------------------


def test_centres_stay_in_the_dilated_mask_and_are_reproducible() -> None:
    image, mask = scene_with_object()
    allowed = dilate_mask(mask, DILATE_PX)
    first = sample_patch_centres(mask, mask.shape, np.random.default_rng(7))
    again = sample_patch_centres(mask, mask.shape, np.random.default_rng(7))
    other = sample_patch_centres(mask, mask.shape, np.random.default_rng(8))
    assert first.shape == (N_PATCHES, 2)
    assert allowed[first[:, 0], first[:, 1]].all()
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first, other)
    # Distinct while the mask is large enough, and some fall in the dilated rim, not only on the object.
    assert len({tuple(c) for c in first}) == N_PATCHES
    assert not mask[first[:, 0], first[:, 1]].all()


def test_dilation_reaches_exactly_the_radius() -> None:
    mask = np.zeros((50, 50), dtype=bool)
    mask[25, 25] = True
    grown = dilate_mask(mask, 6)
    assert grown[25, 31] and grown[19, 25] and not grown[25, 32]
    assert not grown[30, 30]  # sqrt(50) > 6


def test_empty_mask_falls_back_to_the_whole_image() -> None:
    empty = np.zeros((224, 224), dtype=bool)
    centres = sample_patch_centres(empty, empty.shape, np.random.default_rng(0))
    assert centres.shape == (N_PATCHES, 2)
    assert centres.min() >= 0 and centres.max() < 224
    # Spread over the image, not huddled: both halves in both axes are used.
    assert (centres[:, 0] < 112).any() and (centres[:, 0] >= 112).any()
    assert (centres[:, 1] < 112).any() and (centres[:, 1] >= 112).any()


def test_tiny_mask_repeats_centres_inside_it() -> None:
    mask = np.zeros((224, 224), dtype=bool)
    mask[100, 100] = True
    centres = sample_patch_centres(mask, mask.shape, np.random.default_rng(0), dilate_px=2)
    assert centres.shape == (N_PATCHES, 2)
    assert (np.abs(centres - 100) <= 2).all()


def test_mask_from_image_finds_the_object() -> None:
    image, mask = scene_with_object()
    np.testing.assert_array_equal(object_mask_from_image(image, TABLE_RGB, tolerance=30), mask)
    shaded = image.astype(np.int16)
    shaded[~mask] -= 20  # shading within the tolerance is still table
    derived = object_mask_from_image(shaded.astype(np.uint8), TABLE_RGB, tolerance=30)
    np.testing.assert_array_equal(derived, mask)


def test_patch_set_derives_the_mask_when_none_is_given() -> None:
    image, mask = scene_with_object()
    allowed = dilate_mask(mask, DILATE_PX)
    for table_rgb in (TABLE_RGB, None):  # explicit colour, then estimated from the border
        patch_set = extract_patch_set(image, np.random.default_rng(3), table_rgb=table_rgb)
        assert patch_set.patches.shape == (N_PATCHES, 3, NET_INPUT_PX, NET_INPUT_PX)
        assert patch_set.patches.dtype == torch.float32
        assert allowed[patch_set.centres_rc[:, 0], patch_set.centres_rc[:, 1]].all()
    explicit = extract_patch_set(image, np.random.default_rng(3), object_mask=mask)
    np.testing.assert_array_equal(explicit.centres_rc, patch_set.centres_rc)


def test_mask_of_wrong_shape_is_refused() -> None:
    image, _ = scene_with_object()
    with pytest.raises(ValueError, match=r"object mask has shape \(10, 10\), the image is \(224, 224\)"):
        extract_patch_set(image, np.random.default_rng(0), object_mask=np.ones((10, 10), dtype=bool))


def test_crop_is_centred_and_pads_with_edge_pixels() -> None:
    rng = np.random.default_rng(0)
    image = rng.integers(0, 256, (224, 224, 3), dtype=np.uint8)
    full = crop_patches(image, np.array([[50, 60], [0, 223]]), patch_size_px=64, input_size_px=64)
    as_uint8 = (full * 255).round().to(torch.uint8).permute(0, 2, 3, 1).numpy()
    np.testing.assert_array_equal(as_uint8[0], image[50 - 32 : 50 + 32, 60 - 32 : 60 + 32])
    # Centre pixel at offset 32; beyond the top border the first row repeats.
    np.testing.assert_array_equal(as_uint8[1, 32, 32], image[0, 223])
    np.testing.assert_array_equal(as_uint8[1, 0, 32], image[0, 223])
    np.testing.assert_array_equal(as_uint8[1, 32, 63], image[0, 223])


def test_shrunk_patch_is_the_area_mean() -> None:
    rng = np.random.default_rng(1)
    image = rng.integers(0, 256, (224, 224, 3), dtype=np.uint8)
    centres = rng.integers(0, 224, (20, 2))
    full = crop_patches(image, centres, patch_size_px=64, input_size_px=64)
    shrunk = crop_patches(image, centres, patch_size_px=64, input_size_px=32)
    expected = torch.nn.functional.avg_pool2d(full.contiguous(), 2)
    torch.testing.assert_close(shrunk, expected, rtol=0, atol=1e-6)
    # A size that is not a whole factor goes through interpolation and has the same shape.
    assert crop_patches(image, centres, patch_size_px=60, input_size_px=32).shape == (20, 3, 32, 32)


def test_patch_centre_maps_to_the_table_and_back() -> None:
    camera = TopDownCamera(centre_x=0.1, centre_y=-0.05)
    for row, col in [(0, 0), (111, 112), (57, 200), (223, 223)]:
        x, y = patch_centre_to_table(camera, row, col)
        assert camera.table_to_pixel(x, y) == pytest.approx((col + 0.5, row + 0.5))
        assert table_to_patch_centre(camera, x, y) == (row, col)
    # The optical axis meets the table at a pixel corner, bottom-right of pixel (111, 111).
    assert table_to_patch_centre(camera, 0.1, -0.05) == (112, 112)


def test_patch_around_a_table_point() -> None:
    camera = TopDownCamera()
    image, _ = scene_with_object()
    x, y = patch_centre_to_table(camera, 80, 140)
    patch = patch_around(image, camera, x, y)
    expected = crop_patches(image, np.array([[80, 140]]))[0]
    torch.testing.assert_close(patch, expected, rtol=0, atol=0)


# (a) learning ---------------------------------------------------------------------------------


def bar_patches(
    n: int, rng: np.random.Generator, size: int = NET_INPUT_PX
) -> tuple[torch.Tensor, np.ndarray]:
    """Patches of a dark bar on a light background with random angle, offset, size and colours."""
    angles = rng.uniform(0.0, math.pi, n)
    rows, cols = np.mgrid[:size, :size].astype(np.float32)
    centre = (size - 1) / 2.0
    d_col = cols[None] - (centre + rng.uniform(-3, 3, n))[:, None, None]
    d_row = rows[None] - (centre + rng.uniform(-3, 3, n))[:, None, None]
    cos, sin = np.cos(angles)[:, None, None], np.sin(angles)[:, None, None]
    # Image rows run along world -y, so a world angle turns counter-clockwise in the picture.
    along = d_col * cos - d_row * sin
    across = d_col * sin + d_row * cos
    half_length = rng.uniform(9, 14, n)[:, None, None]
    half_width = rng.uniform(1.5, 3.0, n)[:, None, None]
    on_bar = (np.abs(along) < half_length) & (np.abs(across) < half_width)
    background = rng.uniform(0.5, 0.9, (n, 3, 1, 1))
    bar = rng.uniform(0.0, 0.4, (n, 3, 1, 1))
    pixels = np.where(on_bar[:, None], bar, background) + rng.normal(0.0, 0.03, (n, 3, size, size))
    return torch.from_numpy(np.clip(pixels, 0.0, 1.0).astype(np.float32)), angles


def succeeding_bins(bar_angle: float) -> set[int]:
    """A grasp holds the bar when it closes across it: within one bin of perpendicular."""
    across = (angle_to_bin(bar_angle) + N_ANGLE_BINS // 2) % N_ANGLE_BINS
    return {(across + offset) % N_ANGLE_BINS for offset in (-1, 0, 1)}


def bar_records(patches: torch.Tensor, angles: np.ndarray, rng: np.random.Generator) -> list[TrainingRecord]:
    """Two succeeding and two failing executed angles per patch, as exploration would record."""
    records = []
    for patch, angle in zip(patches, angles, strict=True):
        good = sorted(succeeding_bins(float(angle)))
        bad = [b for b in range(N_ANGLE_BINS) if b not in good]
        for _ in range(2):
            records.append(TrainingRecord(patch, int(rng.choice(good)), 1.0))
            records.append(TrainingRecord(patch, int(rng.choice(bad)), 0.0))
    return records


def held_out_hit_rate(model: nn.Module, patches: torch.Tensor, angles: np.ndarray) -> float:
    scores = score_patches(model, patches)
    hits = [int(np.argmax(row)) in succeeding_bins(float(a)) for row, a in zip(scores, angles, strict=True)]
    return float(np.mean(hits))


def test_network_learns_which_angle_grasps_a_bar(one_thread: None) -> None:
    rng = np.random.default_rng(2024)
    train_patches, train_angles = bar_patches(600, rng)
    test_patches, test_angles = bar_patches(300, rng)
    train_records = bar_records(train_patches, train_angles, rng)
    test_records = bar_records(test_patches, test_angles, rng)
    model = build_grasp_net(seed=0)
    optimizer = make_optimizer(model)
    before = mean_loss(model, test_records, N_ANGLE_BINS)
    hit_rate_before = held_out_hit_rate(model, test_patches, test_angles)
    first_epoch = update(model, optimizer, train_records, N_ANGLE_BINS, seed=1, epochs=1)
    last_epoch = update(model, optimizer, train_records, N_ANGLE_BINS, seed=2, epochs=4)
    after = mean_loss(model, test_records, N_ANGLE_BINS)
    hit_rate = held_out_hit_rate(model, test_patches, test_angles)
    chance = 3 / N_ANGLE_BINS
    assert before == pytest.approx(math.log(2), abs=0.02)  # outputs start near 0.5
    assert last_epoch < 0.7 * first_epoch
    assert after < 0.6 * before
    # Margin: the arg-max must hit a succeeding bin at 3x chance (1/6); ~0.9 is typical.
    assert hit_rate >= 3 * chance, (hit_rate_before, hit_rate)


def test_update_is_reproducible_from_its_seed(one_thread: None) -> None:
    rng = np.random.default_rng(5)
    patches, angles = bar_patches(40, rng)
    records = bar_records(patches, angles, rng)
    results = []
    for _ in range(2):
        model = build_grasp_net(seed=3)
        loss = update(model, make_optimizer(model), records, N_ANGLE_BINS, seed=11, epochs=2)
        results.append((loss, model.state_dict()))
    assert results[0][0] == results[1][0]
    for name, tensor in results[0][1].items():
        assert torch.equal(tensor, results[1][1][name]), name


def test_update_trains_only_the_executed_output(one_thread: None) -> None:
    rng = np.random.default_rng(6)
    patches, _ = bar_patches(8, rng)
    model = build_grasp_net(seed=0, config=GRASP_CONFIG)
    last = model.classifier[-1]
    before = last.weight.detach().clone()
    records = [TrainingRecord(patch, 4, 1.0) for patch in patches]
    update(model, torch.optim.SGD(model.parameters(), lr=0.1), records, N_ANGLE_BINS, seed=0, epochs=1)
    changed_rows = (last.weight.detach() != before).any(dim=1)
    assert changed_rows.tolist() == [row == 4 for row in range(N_ANGLE_BINS)]


def test_bad_records_are_refused() -> None:
    patch = torch.zeros(3, NET_INPUT_PX, NET_INPUT_PX)
    model = build_grasp_net(seed=0)
    optimizer = make_optimizer(model)
    with pytest.raises(TrainingError, match="no records"):
        update(model, optimizer, [], N_ANGLE_BINS, seed=0)
    with pytest.raises(TrainingError, match=r"output index 18, valid range 0\.\.17"):
        update(model, optimizer, [TrainingRecord(patch, 18, 1.0)], N_ANGLE_BINS, seed=0)
    with pytest.raises(TrainingError, match=r"target 1\.5, targets lie in \[0, 1\]"):
        update(model, optimizer, [TrainingRecord(patch, 0, 1.5)], N_ANGLE_BINS, seed=0)


def test_grasp_targets() -> None:
    assert grasp_target(lifted=False, snatched=False, alpha=0.2) == 0.0
    assert grasp_target(lifted=True, snatched=False, alpha=0.2) == 1.0
    assert grasp_target(lifted=True, snatched=True, alpha=0.25) == 0.75
    with pytest.raises(TrainingError, match="cannot be snatched"):
        grasp_target(lifted=False, snatched=True, alpha=0.2)


def test_adversary_net_has_one_output_per_push() -> None:
    model = build_adversary_net(seed=0)
    logits = model(torch.rand(5, 3, NET_INPUT_PX, NET_INPUT_PX))
    assert logits.shape == (5, 6)
    with pytest.raises(ValueError, match="a grasp net has 18 outputs"):
        build_grasp_net(seed=0, config=ADVERSARY_CONFIG)


def test_initialisation_follows_the_seed() -> None:
    first, again, other = build_grasp_net(seed=1), build_grasp_net(seed=1), build_grasp_net(seed=2)
    weight = "features.0.weight"
    assert torch.equal(first.state_dict()[weight], again.state_dict()[weight])
    assert not torch.equal(first.state_dict()[weight], other.state_dict()[weight])


# (b) policy -----------------------------------------------------------------------------------


class PlantedScores(nn.Module):
    """Stands in for the network: returns fixed logits whatever the patches."""

    def __init__(self, logits: torch.Tensor) -> None:
        super().__init__()
        self.logits = logits

    def forward(self, patches: torch.Tensor) -> torch.Tensor:
        return self.logits[: patches.shape[0]]


def planted_policy(schedule: EpsilonSchedule) -> tuple[GraspPolicy, tuple[int, int]]:
    logits = torch.from_numpy(
        np.random.default_rng(0).normal(size=(N_PATCHES, N_ANGLE_BINS)).astype(np.float32)
    )
    best = (37, 11)
    logits[best] = 10.0
    return GraspPolicy(PlantedScores(logits), TopDownCamera(), schedule), best


def test_policy_is_greedy_at_test_time() -> None:
    policy, best = planted_policy(EpsilonSchedule(start=1.0, end=1.0))
    image, mask = scene_with_object()
    rng = np.random.default_rng(0)
    candidates = policy.candidates(image, rng, object_mask=mask)
    for episode in range(30):
        choice = policy.decide(candidates, rng, training=False, episode=episode)
        assert (choice.patch_index, choice.angle_bin) == best
        assert not choice.explored
    assert choice.scores.shape == (N_PATCHES, N_ANGLE_BINS)
    assert np.unravel_index(np.argmax(choice.scores), choice.scores.shape) == best
    row, col = candidates.centres_rc[best[0]]
    assert (choice.row, choice.col) == (row, col)
    assert (choice.x, choice.y) == patch_centre_to_table(policy.camera, row, col)
    assert choice.theta == bin_to_angle(best[1])


def test_greedy_choice_leaves_the_generator_alone() -> None:
    scores = np.random.default_rng(0).random((N_PATCHES, N_ANGLE_BINS))
    rng = np.random.default_rng(9)
    state = rng.bit_generator.state
    assert choose_from_scores(scores, 0.0, rng)[:2] == np.unravel_index(np.argmax(scores), scores.shape)
    assert rng.bit_generator.state == state


def test_policy_explores_during_training() -> None:
    policy, best = planted_policy(EpsilonSchedule(start=0.5, end=0.5))
    image, mask = scene_with_object()
    rng = np.random.default_rng(1)
    candidates = policy.candidates(image, rng, object_mask=mask)
    choices = [policy.decide(candidates, rng, training=True, episode=e) for e in range(400)]
    explored = [c for c in choices if c.explored]
    assert 0.4 <= len(explored) / len(choices) <= 0.6
    assert all((c.patch_index, c.angle_bin) == best for c in choices if not c.explored)
    assert len({(c.patch_index, c.angle_bin) for c in explored}) > 100


def test_a_session_explores_among_the_best_scored_alternatives() -> None:
    scores = np.random.default_rng(0).random((N_PATCHES, N_ANGLE_BINS))
    ranked = [tuple(int(v) for v in np.unravel_index(i, scores.shape)) for i in np.argsort(-scores.ravel())]
    rng = np.random.default_rng(3)
    drawn = [choose_from_scores(scores, 1.0, rng, top_k=5) for _ in range(500)]
    assert all(explored for *_, explored in drawn)
    # Every draw is one of the five best pairs after the arg-max, each drawn about equally often.
    picks = [(patch, angle) for patch, angle, _ in drawn]
    assert set(picks) == set(ranked[1:6])
    assert min(picks.count(p) for p in ranked[1:6]) > 60
    assert SESSION_SCHEDULE.top_k == SESSION_TOP_K
    with pytest.raises(ValueError, match="top_k must be >= 1"):
        EpsilonSchedule(top_k=0)


def test_epsilon_schedule_decays_then_holds() -> None:
    schedule = EpsilonSchedule(start=0.3, end=0.05, decay_episodes=45)
    assert schedule.epsilon(0) == 0.3
    assert schedule.epsilon(45) == pytest.approx(0.05)
    assert schedule.epsilon(1000) == pytest.approx(0.05)
    values = [schedule.epsilon(e) for e in range(50)]
    assert values == sorted(values, reverse=True)
    with pytest.raises(ValueError, match=r"epsilon must lie in \[0, 1\]"):
        EpsilonSchedule(start=1.5)


def test_policy_runs_on_the_real_network() -> None:
    policy = GraspPolicy(build_grasp_net(seed=0), TopDownCamera())
    image, mask = scene_with_object()
    rng = np.random.default_rng(2)
    choice = policy.decide(policy.candidates(image, rng, object_mask=mask), rng, training=False)
    assert np.unravel_index(np.argmax(choice.scores), choice.scores.shape) == (
        choice.patch_index,
        choice.angle_bin,
    )
    assert dilate_mask(mask, DILATE_PX)[choice.row, choice.col]
    assert policy.model.training  # scoring borrowed eval mode and gave the model back as it was
    candidates = policy.candidates(image, rng, object_mask=mask)
    choice = policy.decide(candidates, rng, training=True, episode=0)
    record = grasp_record(candidates, choice, grasp_target(lifted=True, snatched=True, alpha=0.2))
    assert torch.equal(record.patch, candidates.patches[choice.patch_index])
    assert record.patch.untyped_storage().data_ptr() != candidates.patches.untyped_storage().data_ptr()
    assert (record.output_index, record.target) == (choice.angle_bin, pytest.approx(0.8))


# (c) checkpoints ------------------------------------------------------------------------------

INFO = CheckpointInfo(object_name="bottle", condition="simulated", engine="mujoco", seed=4, episodes_seen=27)


def saved(tmp_path, seed: int = 3):
    model = build_grasp_net(seed=seed)
    path = tmp_path / "run" / "bottle_simulated.safetensors"
    save_checkpoint(path, model, INFO)
    return model, path


def test_checkpoint_round_trips_exactly(tmp_path) -> None:
    model, path = saved(tmp_path)
    loaded = load_checkpoint(path, expected_config=GRASP_CONFIG)
    original, restored = model.state_dict(), loaded.model.state_dict()
    assert original.keys() == restored.keys()
    for name in original:
        assert torch.equal(original[name], restored[name]), name
    patches = torch.rand(4, 3, NET_INPUT_PX, NET_INPUT_PX)
    np.testing.assert_array_equal(score_patches(model, patches), score_patches(loaded.model, patches))
    assert loaded.info == INFO
    assert loaded.config == GRASP_CONFIG
    assert loaded.package_version == package_version()
    sidecar = json.loads(sidecar_path(path).read_text())
    assert sidecar_path(path) == path.with_name("bottle_simulated.json")
    assert {k: sidecar[k] for k in ("object", "condition", "engine", "seed", "episodes_seen")} == {
        "object": "bottle",
        "condition": "simulated",
        "engine": "mujoco",
        "seed": 4,
        "episodes_seen": 27,
    }
    assert sidecar["architecture"] == ARCHITECTURE
    assert sidecar["input_size_px"] == NET_INPUT_PX
    assert sidecar["config"] == GRASP_CONFIG.to_dict()
    assert sidecar["package_version"] == package_version()


def test_adversary_checkpoint_round_trips(tmp_path) -> None:
    model = build_adversary_net(seed=1)
    path = tmp_path / "adversary.safetensors"
    save_checkpoint(path, model, INFO)
    loaded = load_checkpoint(path, expected_config=ADVERSARY_CONFIG)
    assert loaded.config.n_outputs == 6
    assert torch.equal(
        model.state_dict()["classifier.7.weight"], loaded.model.state_dict()["classifier.7.weight"]
    )


def test_truncated_checkpoint_is_refused(tmp_path) -> None:
    _, path = saved(tmp_path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="truncated, corrupted") as error:
        load_checkpoint(path)
    assert str(path) in str(error.value)


def test_garbage_checkpoint_is_refused(tmp_path) -> None:
    _, path = saved(tmp_path)
    garbage = np.random.default_rng(0).integers(0, 256, 5000, dtype=np.uint8).tobytes()
    path.write_bytes(garbage)
    with pytest.raises(CheckpointError, match="does not match|do not match"):
        load_checkpoint(path)
    # Even with a sidecar whose hash agrees, the bytes are not safetensors.
    sidecar = json.loads(sidecar_path(path).read_text())
    sidecar["weights_sha256"] = hashlib.sha256(garbage).hexdigest()
    sidecar_path(path).write_text(json.dumps(sidecar))
    with pytest.raises(CheckpointError, match="not a valid safetensors file") as error:
        load_checkpoint(path)
    assert str(path) in str(error.value)


def test_missing_sidecar_is_refused(tmp_path) -> None:
    _, path = saved(tmp_path)
    sidecar_path(path).unlink()
    with pytest.raises(CheckpointError, match=r"its sidecar .*bottle_simulated\.json is missing"):
        load_checkpoint(path)


def test_missing_weights_file_is_refused(tmp_path) -> None:
    with pytest.raises(CheckpointError, match="no such checkpoint file"):
        load_checkpoint(tmp_path / "absent.safetensors")


def test_wrong_architecture_is_refused(tmp_path) -> None:
    _, path = saved(tmp_path)
    with pytest.raises(CheckpointError, match="architecture mismatch") as error:
        load_checkpoint(path, expected_config=ADVERSARY_CONFIG)
    assert str(path) in str(error.value)
    # A sidecar that claims other layer sizes than the tensors have.
    sidecar = json.loads(sidecar_path(path).read_text())
    sidecar["config"]["fc_width"] = 128
    sidecar_path(path).write_text(json.dumps(sidecar))
    with pytest.raises(CheckpointError, match=r"tensor classifier\.2\.weight is \(256, 192\)"):
        load_checkpoint(path)
    sidecar["architecture"] = "resnet"
    sidecar_path(path).write_text(json.dumps(sidecar))
    with pytest.raises(CheckpointError, match="architecture 'resnet', this code builds"):
        load_checkpoint(path)


def test_missing_tensor_is_refused(tmp_path) -> None:
    model, path = saved(tmp_path)
    tensors = {k: v.contiguous() for k, v in model.state_dict().items() if k != "classifier.7.bias"}
    data = save_tensors(tensors)
    path.write_bytes(data)
    sidecar = json.loads(sidecar_path(path).read_text())
    sidecar["weights_sha256"] = hashlib.sha256(data).hexdigest()
    sidecar_path(path).write_text(json.dumps(sidecar))
    with pytest.raises(CheckpointError, match=r"missing \['classifier\.7\.bias'\], unexpected none"):
        load_checkpoint(path)


def test_corrupt_sidecar_is_refused(tmp_path) -> None:
    _, path = saved(tmp_path)
    sidecar_path(path).write_text("{not json")
    with pytest.raises(CheckpointError, match=r"bottle_simulated\.json: not valid JSON"):
        load_checkpoint(path)
    sidecar_path(path).write_text(json.dumps({"format": "hagbench-grasp-net-checkpoint/1"}))
    with pytest.raises(CheckpointError, match="missing fields object, condition, engine"):
        load_checkpoint(path)


# (f) speed ------------------------------------------------------------------------------------


@pytest.mark.skipif(os.environ.get("HAGBENCH_SKIP_PERF") == "1", reason="HAGBENCH_SKIP_PERF=1")
def test_a_decision_fits_its_budget_on_one_thread() -> None:
    # The decision's own cost on one core: this process's CPU time, and the fastest of ten, as the
    # suite's other worker and its subprocesses slow the others (a loaded CI run measured a wall
    # median of 89 ms, fastest 58 ms; a quiet process 49-55 ms).
    times_ms = time_decision_runs(n_patches=N_PATCHES, threads=1, repeats=10, clock=time.process_time)
    assert min(times_ms) <= DECISION_BUDGET_MS, f"fastest {min(times_ms):.1f} ms of {times_ms}"
