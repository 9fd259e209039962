"""A log written by the Rust side (us_log, via `us-testkit log-selftest`) read with the
official Python `mcap` package: schemas, JSON messages, protobuf images, metadata, header.

`/us/image` is protobuf with Foxglove's official `foxglove.RawImage` schema: the schema
data is a serialized FileDescriptorSet, decoded here with the official `protobuf`
package the way Foxglove and `mcap-protobuf-support` do it."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.reader import make_reader

ROOT = Path(__file__).resolve().parents[2]
TARGET = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
BINARY = TARGET / "debug" / "us-testkit"

EPISODES, SAMPLES = 2, 5

SCHEMAS = {
    "/us/image": "foxglove.RawImage",
    "/us/probe_pose": "foxglove.PoseInFrame",
    "/tf": "foxglove.FrameTransforms",
    "/us/joint_state": "us.JointState",
    "/us/wrench": "us.Wrench",
    "/us/action": "us.Action",
    "/us/label": "us.Label",
    "/us/quality": "us.Quality",
    "/us/episode": "us.Episode",
}


def expected_image(e: int, i: int, n: int = 224) -> np.ndarray:
    """The closed-form image of `us_log::synthetic::pixel` (sample i of episode e)."""
    r, c = np.mgrid[0:n, 0:n].astype(np.int64)
    v = 7 * r + 13 * c + 31 * i + 101 * e + ((2654435761 * r * c + 40503 * i) >> 7)
    return (v % 256).astype(np.uint8)


def protobuf_class(schema):
    """The message class of a protobuf MCAP schema (FileDescriptorSet, dependencies first)."""
    fds = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
    pool = descriptor_pool.DescriptorPool()
    for fd in fds.file:
        pool.Add(fd)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))


@pytest.fixture(scope="module")
def log_path(tmp_path_factory) -> Path:
    if not BINARY.exists():
        pytest.skip(f"{BINARY} is not built: run `cargo build -p us_runtime` first")
    path = tmp_path_factory.mktemp("mcap") / "selftest.mcap"
    subprocess.run(
        [BINARY, "log-selftest", "--out", path, "--episodes", str(EPISODES)]
        + ["--samples", str(SAMPLES), "--chunk-size", "200000"],
        check=True,
        capture_output=True,
    )
    return path


def test_official_reader_sees_schemas_header_and_config(log_path):
    with open(log_path, "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        assert header.library.startswith("us-runtime ")
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        topics = {c.topic: summary.schemas[c.schema_id] for c in summary.channels.values()}
        assert {t: s.name for t, s in topics.items()} == SCHEMAS
        for topic, s in topics.items():
            if topic == "/us/image":
                assert s.encoding == "protobuf"
                fds = descriptor_pb2.FileDescriptorSet.FromString(s.data)
                assert [f.name for f in fds.file] == [
                    "google/protobuf/timestamp.proto",
                    "foxglove/RawImage.proto",
                ]
                fields = {f.name: f.number for f in protobuf_class(s).DESCRIPTOR.fields}
                assert fields == {
                    "timestamp": 1,
                    "frame_id": 7,
                    "width": 2,
                    "height": 3,
                    "encoding": 4,
                    "step": 5,
                    "data": 6,
                }
            else:
                assert s.encoding == "jsonschema"
                assert json.loads(s.data)["title"] == s.name
        encodings = {c.topic: c.message_encoding for c in summary.channels.values()}
        assert encodings.pop("/us/image") == "protobuf"
        assert set(encodings.values()) == {"json"}
        assert {ci.compression for ci in summary.chunk_indexes} == {"zstd"}
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        assert meta["us.config"]["toml"] == "[sim]\nseed = 7\n"
        # Log times count from the recording's wall-clock start (synthetic logs pin it to
        # 2027-01-15T08:00:00Z), so viewers date the recording instead of showing 1970.
        start = int(meta["us.recording"]["start_time_ns"])
        assert start == 1_800_000_000_000_000_000
        assert meta["us.recording"]["start_utc"] == "2027-01-15T08:00:00.000000000Z"
        assert summary.statistics.message_start_time >= start
        n = sum(1 for _ in reader.iter_messages())
        assert n == summary.statistics.message_count
        assert summary.statistics.channel_message_counts  # per-channel counts present


def recording_start_ns(reader) -> int:
    """The wall-clock start that log times count from (metadata ``us.recording``)."""
    meta = {m.name: m.metadata for m in reader.iter_metadata()}
    return int(meta["us.recording"]["start_time_ns"])


def test_images_decode_to_what_was_written(log_path):
    images, poses, episodes = [], [], []
    image_class = None
    with open(log_path, "rb") as f:
        reader = make_reader(f)
        start = recording_start_ns(reader)
        for schema, channel, message in reader.iter_messages():
            if channel.topic == "/us/image":
                assert schema.name == "foxglove.RawImage"
                image_class = image_class or protobuf_class(schema)
                img = image_class.FromString(message.data)
                stamp = img.timestamp.seconds * 1_000_000_000 + img.timestamp.nanos
                # Messages carry sim time; log time adds the recording's start.
                assert stamp == message.log_time - start
                assert (img.width, img.height, img.step) == (224, 224, 224)
                assert img.encoding == "mono8" and img.frame_id == "probe"
                images.append(np.frombuffer(img.data, np.uint8))
                continue
            msg = json.loads(message.data)
            stamp = (
                msg["transforms"][0]["timestamp"] if channel.topic == "/tf" else msg["timestamp"]
            )
            assert stamp["sec"] * 1_000_000_000 + stamp["nsec"] == message.log_time - start
            if channel.topic == "/us/probe_pose":
                q = msg["pose"]["orientation"]
                poses.append([q["w"], q["x"], q["y"], q["z"]])
                assert msg["frame_id"] == "base"
            elif channel.topic == "/us/episode":
                episodes.append((msg["index"], msg["event"], msg["phantom_seed"], msg["outcome"]))
    assert len(images) == EPISODES * SAMPLES
    for k, img in enumerate(images):
        e, i = divmod(k, SAMPLES)
        assert img.size == 224 * 224
        np.testing.assert_array_equal(img.reshape(224, 224), expected_image(e, i))
    q = np.array(poses)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    assert (q[:, 0] >= 0).all()
    assert episodes == [
        (0, "start", 100, ""),
        (0, "end", 100, "reached"),
        (1, "start", 101, ""),
        (1, "end", 101, "timeout"),
    ]


def test_ecosystem_decoders_read_the_images_with_foxglove_s_own_schema(log_path):
    """mcap-protobuf-support decodes /us/image, whose schema is Foxglove's RawImage exactly."""
    from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
    from mcap_protobuf.decoder import DecoderFactory

    official = {(f.name, f.number, f.type) for f in RawImage.DESCRIPTOR.fields}
    seen = 0
    with open(log_path, "rb") as f:
        start = recording_start_ns(make_reader(f))
        f.seek(0)
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, _, message, image in reader.iter_decoded_messages(topics=["/us/image"]):
            ours = {(d.name, d.number, d.type) for d in protobuf_class(schema).DESCRIPTOR.fields}
            assert ours == official
            e, i = divmod(seen, SAMPLES)
            assert (image.width, image.height, image.step, image.encoding) == (
                224,
                224,
                224,
                "mono8",
            )
            pixels = np.frombuffer(image.data, np.uint8).reshape(224, 224)
            np.testing.assert_array_equal(pixels, expected_image(e, i))
            assert image.timestamp.ToNanoseconds() == message.log_time - start
            # The official class parses our bytes to the same message.
            assert RawImage.FromString(message.data).data == image.data
            seen += 1
    assert seen == EPISODES * SAMPLES
