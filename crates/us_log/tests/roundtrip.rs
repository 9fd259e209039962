//! Real MCAP files in a temp dir: write, read back exactly, check them with
//! the official `mcap` crate's reader, damage them and recover.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use us_log::reader::ProblemKind;
use us_log::synthetic::{self, SyntheticSpec};
use us_log::{schemas, Compression, LogError, Status};

fn spec() -> SyntheticSpec {
    SyntheticSpec {
        episodes: 3,
        samples: 12,
        image_size: 224,
        with_quality: true,
        speckle: false,
    }
}

/// Writes the synthetic recording with ~3 samples per chunk, so files have many chunks.
fn write(dir: &Path, name: &str, spec: &SyntheticSpec, compression: Compression) -> PathBuf {
    let path = dir.join(name);
    synthetic::write_synthetic(&path, spec, &synthetic::options(compression, 200_000)).unwrap();
    path
}

/// Offsets and lengths of the data chunks, from the official reader's summary.
fn chunks(path: &Path) -> Vec<mcap::records::ChunkIndex> {
    let bytes = std::fs::read(path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
    summary.chunk_indexes.clone()
}

/// Messages the official crate recovers from a damaged file, the way its
/// `recover` example does: no end magic required, stop at the first error.
fn official_recovered_messages(path: &Path) -> u64 {
    let file = std::io::BufReader::new(std::fs::File::open(path).unwrap());
    let options = mcap::sans_io::LinearReaderOptions::default().with_skip_end_magic(true);
    let mut n = 0;
    for m in mcap::io::MessageReader::new_with_options(file, options) {
        match m {
            Ok(_) => n += 1,
            Err(_) => break,
        }
    }
    n
}

fn assert_sample_matches(ep: &us_log::EpisodeData, spec: &SyntheticSpec, e: u32, i: usize) {
    let s = synthetic::sample(spec, e, i as u32);
    let px = (s.size * s.size) as usize;
    assert_eq!(ep.time_ns[i], s.sample.time_ns, "time of e{e} s{i}");
    assert!(
        ep.images[i * px..(i + 1) * px] == s.image[..],
        "image of e{e} s{i}"
    );
    assert_eq!(
        ep.position[i * 3..i * 3 + 3],
        s.sample.position,
        "position e{e} s{i}"
    );
    assert_eq!(
        ep.orientation[i * 4..i * 4 + 4],
        s.sample.orientation,
        "orientation e{e} s{i}"
    );
    assert_eq!(
        ep.wrench[i * 6..i * 6 + 6],
        s.sample.wrench,
        "wrench e{e} s{i}"
    );
    assert_eq!(
        ep.action[i * 7..i * 7 + 7],
        s.action.action,
        "action e{e} s{i}"
    );
    assert_eq!(ep.action_executed[i], s.action.executed);
    assert_eq!(
        ep.joints[i * 6..i * 6 + 6],
        s.sample.joints,
        "joints e{e} s{i}"
    );
    assert_eq!(
        ep.joint_velocities[i * 6..i * 6 + 6],
        s.sample.joint_velocities
    );
    assert_eq!(ep.label[i], s.sample.label.acceptable);
    assert_eq!(ep.label_distance_m[i], s.sample.label.distance_m);
    assert_eq!(ep.label_angle_rad[i], s.sample.label.angle_rad);
    assert_eq!(
        ep.label_centroid_offset_mm[i],
        s.sample.label.centroid_offset_mm
    );
    match s.quality {
        Some(q) => assert_eq!(ep.quality[i], q),
        None => assert!(ep.quality[i].is_nan()),
    }
}

#[test]
fn episodes_read_back_exactly_every_field() {
    let dir = tempfile::tempdir().unwrap();
    let spec = spec();
    let path = write(dir.path(), "a.mcap", &spec, Compression::Zstd);
    let eps = us_log::read_episodes(&path).unwrap();
    assert_eq!(eps.len(), 3);
    for (e, ep) in eps.iter().enumerate() {
        let e = e as u32;
        assert_eq!(ep.index, e);
        assert_eq!(ep.phantom_seed, 100 + u64::from(e));
        assert_eq!(ep.n, spec.samples as usize);
        assert_eq!((ep.width, ep.height), (224, 224));
        assert_eq!(ep.images.len(), ep.n * 224 * 224);
        assert_eq!(ep.start_time_ns, synthetic::episode_start_ns(&spec, e));
        assert_eq!(
            ep.outcome.as_deref(),
            Some(if e % 2 == 0 { "reached" } else { "timeout" })
        );
        let first = synthetic::sample(&spec, e, 0);
        assert_eq!(ep.start_position, first.sample.position);
        assert_eq!(ep.start_orientation, first.sample.orientation);
        assert_eq!(ep.joint_names, synthetic::JOINT_NAMES);
        for i in 0..ep.n {
            assert_sample_matches(ep, &spec, e, i);
        }
    }
}

#[test]
fn quality_is_nan_when_not_logged() {
    let dir = tempfile::tempdir().unwrap();
    let spec = SyntheticSpec {
        episodes: 1,
        samples: 4,
        with_quality: false,
        ..spec()
    };
    let path = write(dir.path(), "q.mcap", &spec, Compression::Lz4);
    let eps = us_log::read_episodes(&path).unwrap();
    assert_eq!(eps[0].n, 4);
    assert!(eps[0].quality.iter().all(|q| q.is_nan()));
    let report = us_log::inspect(&path).unwrap();
    assert!(report.quality.is_none());
    assert_eq!(report.compression.get("lz4").copied(), Some(report.chunks));
}

#[test]
fn a_log_declares_the_quality_channel_only_when_it_carries_q() {
    let dir = tempfile::tempdir().unwrap();
    let topics = |with_quality: bool| {
        let spec = SyntheticSpec {
            with_quality,
            ..spec()
        };
        let path = write(
            dir.path(),
            &format!("q{with_quality}.mcap"),
            &spec,
            Compression::Zstd,
        );
        let bytes = std::fs::read(&path).unwrap();
        let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
        let mut t: Vec<String> = summary.channels.values().map(|c| c.topic.clone()).collect();
        t.sort();
        t
    };
    let (with, without) = (topics(true), topics(false));
    assert!(with.iter().any(|t| t == schemas::QUALITY.topic));
    let mut expected = with.clone();
    expected.retain(|t| t != schemas::QUALITY.topic);
    assert_eq!(without, expected);
    // A writer without the channel refuses a q value instead of losing it silently.
    let options = us_log::LogOptions {
        quality: false,
        ..synthetic::options(Compression::Zstd, 200_000)
    };
    let mut w = us_log::LogWriter::create(dir.path().join("refused.mcap"), &options).unwrap();
    let err = synthetic::write_episodes(&mut w, &spec(), true).unwrap_err();
    assert!(
        matches!(err, LogError::InvalidInput(_)) && err.to_string().contains("/us/quality"),
        "{err}"
    );
}

/// A minimal JSON Schema check (type, required, properties, items, min/maxItems,
/// minimum/maximum, enum): enough for the schemas the writer embeds.
fn validate(schema: &serde_json::Value, v: &serde_json::Value, at: &str) {
    use serde_json::Value;
    if let Some(t) = schema.get("type").and_then(Value::as_str) {
        let ok = match t {
            "object" => v.is_object(),
            "array" => v.is_array(),
            "string" => v.is_string(),
            "boolean" => v.is_boolean(),
            "integer" => v.is_u64() || v.is_i64(),
            "number" => v.is_number(),
            other => panic!("schema type {other} at {at} not handled"),
        };
        assert!(ok, "{at}: expected {t}, got {v}");
    }
    if let Some(req) = schema.get("required").and_then(Value::as_array) {
        for r in req {
            let r = r.as_str().unwrap();
            assert!(
                v.get(r).is_some(),
                "{at}: required field {r} missing in {v}"
            );
        }
    }
    if let (Some(props), Some(obj)) = (
        schema.get("properties").and_then(Value::as_object),
        v.as_object(),
    ) {
        for (k, sub) in props {
            if let Some(x) = obj.get(k) {
                validate(sub, x, &format!("{at}.{k}"));
            }
        }
    }
    if let (Some(items), Some(arr)) = (schema.get("items"), v.as_array()) {
        for (i, x) in arr.iter().enumerate() {
            validate(items, x, &format!("{at}[{i}]"));
        }
    }
    if let Some(arr) = v.as_array() {
        if let Some(n) = schema.get("minItems").and_then(Value::as_u64) {
            assert!(arr.len() as u64 >= n, "{at}: fewer than {n} items");
        }
        if let Some(n) = schema.get("maxItems").and_then(Value::as_u64) {
            assert!(arr.len() as u64 <= n, "{at}: more than {n} items");
        }
    }
    if let Some(x) = v.as_f64() {
        if let Some(lo) = schema.get("minimum").and_then(Value::as_f64) {
            assert!(x >= lo, "{at}: {x} < minimum {lo}");
        }
        if let Some(hi) = schema.get("maximum").and_then(Value::as_f64) {
            assert!(x <= hi, "{at}: {x} > maximum {hi}");
        }
    }
    if let Some(allowed) = schema.get("enum").and_then(Value::as_array) {
        assert!(allowed.contains(v), "{at}: {v} not in {allowed:?}");
    }
}

#[test]
fn official_reader_sees_foxglove_schemas_and_valid_messages() {
    let dir = tempfile::tempdir().unwrap();
    let spec = SyntheticSpec {
        episodes: 2,
        samples: 3,
        ..spec()
    };
    let path = write(dir.path(), "s.mcap", &spec, Compression::Zstd);
    let bytes = std::fs::read(&path).unwrap();
    let mut counts: BTreeMap<String, u64> = BTreeMap::new();
    let expected: BTreeMap<&str, &str> = schemas::CHANNELS
        .iter()
        .map(|c| (c.topic, c.schema_name))
        .collect();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let ch = &m.channel;
        let schema = ch.schema.as_ref().expect("every channel has a schema");
        assert_eq!(
            expected[ch.topic.as_str()],
            schema.name,
            "schema of {}",
            ch.topic
        );
        assert_eq!(m.log_time, m.publish_time);
        // Log time is the recording's wall-clock start plus the sim time the message carries.
        let sim_ns = m.log_time - synthetic::START_TIME_NS;
        if ch.topic == "/us/image" {
            // Foxglove's protobuf foxglove.RawImage: a FileDescriptorSet schema.
            assert_eq!(schema.encoding, "protobuf");
            assert_eq!(ch.message_encoding, "protobuf");
            assert_eq!(
                &schema.data[..],
                &us_log::proto::raw_image_descriptor_set()[..]
            );
            let img = us_log::proto::decode_raw_image(&m.data).unwrap();
            assert_eq!(img.time_ns, sim_ns);
            assert_eq!((img.encoding, img.frame_id), ("mono8", "probe"));
            assert_eq!((img.width, img.height, img.step), (224, 224, 224));
            assert_eq!(img.data.len(), 224 * 224);
            *counts.entry(ch.topic.clone()).or_insert(0) += 1;
            continue;
        }
        assert_eq!(schema.encoding, "jsonschema");
        assert_eq!(ch.message_encoding, "json");
        let schema_json: serde_json::Value = serde_json::from_slice(&schema.data).unwrap();
        let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
        validate(&schema_json, &v, &ch.topic);
        // Every message carries its sim time as its timestamp.
        let ts = v
            .get("timestamp")
            .or_else(|| v["transforms"][0].get("timestamp"));
        let ts = ts.unwrap_or_else(|| panic!("{}: no timestamp", ch.topic));
        let ns = ts["sec"].as_u64().unwrap() * 1_000_000_000 + ts["nsec"].as_u64().unwrap();
        assert_eq!(ns, sim_ns, "{}", ch.topic);
        match ch.topic.as_str() {
            "/us/probe_pose" => {
                assert_eq!(v["frame_id"], "base");
                let q = &v["pose"]["orientation"];
                let n: f64 = ["x", "y", "z", "w"]
                    .iter()
                    .map(|k| q[k].as_f64().unwrap().powi(2))
                    .sum();
                assert!((n - 1.0).abs() < 1e-12 && q["w"].as_f64().unwrap() >= 0.0);
            }
            "/tf" => {
                let tf = v["transforms"].as_array().unwrap();
                assert_eq!(tf[0]["parent_frame_id"], "world");
                assert_eq!(tf[0]["child_frame_id"], "base");
                assert_eq!(tf.last().unwrap()["child_frame_id"], "probe");
            }
            "/us/wrench" => assert_eq!(v["frame_id"], "ft_sensor"),
            _ => {}
        }
        *counts.entry(ch.topic.clone()).or_insert(0) += 1;
    }
    let samples = u64::from(spec.episodes * spec.samples);
    for topic in [
        "/us/image",
        "/us/probe_pose",
        "/tf",
        "/us/joint_state",
        "/us/wrench",
    ] {
        assert_eq!(counts[topic], samples, "{topic}");
    }
    assert_eq!(counts["/us/episode"], 2 * u64::from(spec.episodes));
}

#[test]
fn header_metadata_and_compression_are_as_configured() {
    let dir = tempfile::tempdir().unwrap();
    let path = write(dir.path(), "m.mcap", &spec(), Compression::Zstd);
    let bytes = std::fs::read(&path).unwrap();
    let header = mcap::read::LinearReader::new(&bytes)
        .unwrap()
        .find_map(|r| match r.unwrap() {
            mcap::records::Record::Header(h) => Some(h),
            _ => None,
        })
        .unwrap();
    assert!(
        header.library.starts_with("us-runtime "),
        "{}",
        header.library
    );
    assert_eq!(header.profile, "");
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    assert!(
        summary.chunk_indexes.len() > 5,
        "{} chunks",
        summary.chunk_indexes.len()
    );
    assert!(summary
        .chunk_indexes
        .iter()
        .all(|c| c.compression == "zstd"));
    let idx = summary
        .metadata_indexes
        .iter()
        .find(|m| m.name == "us.config")
        .expect("us.config metadata");
    let meta = mcap::read::metadata(&bytes, idx).unwrap();
    assert_eq!(meta.metadata["toml"], "[sim]\nseed = 7\n");
    let stats = summary.stats.unwrap();
    let report = us_log::inspect(&path).unwrap();
    assert_eq!(report.status, Status::Complete);
    assert_eq!(report.messages, stats.message_count);
    assert!(report.config_embedded);
}

#[test]
fn zstd_level_reaches_the_compressor_and_fast_levels_read_back_exactly() {
    // Speckle images: the fast level skips entropy coding of literals, so its
    // file is larger; both must read back to the same episodes.
    let spec = SyntheticSpec {
        speckle: true,
        ..spec()
    };
    let dir = tempfile::tempdir().unwrap();
    let mut sizes = Vec::new();
    let mut read = Vec::new();
    for level in [-5, 9] {
        let path = dir.path().join(format!("level{level}.mcap"));
        let options = us_log::LogOptions {
            zstd_level: level,
            ..synthetic::options(Compression::Zstd, 200_000)
        };
        synthetic::write_synthetic(&path, &spec, &options).unwrap();
        assert_eq!(official_recovered_messages(&path), {
            let r = us_log::inspect(&path).unwrap();
            assert_eq!(r.status, Status::Complete);
            r.messages
        });
        sizes.push(std::fs::metadata(&path).unwrap().len());
        read.push(us_log::read_episodes(&path).unwrap());
    }
    assert!(
        sizes[0] as f64 > 1.05 * sizes[1] as f64,
        "level -5 wrote {} bytes, level 9 {}: the level did not reach zstd",
        sizes[0],
        sizes[1]
    );
    assert_eq!(read[0], read[1]);
}

#[test]
fn inspect_counts_a_good_log() {
    let dir = tempfile::tempdir().unwrap();
    let spec = spec();
    let path = write(dir.path(), "i.mcap", &spec, Compression::Zstd);
    let r = us_log::inspect(&path).unwrap();
    assert_eq!(r.status, Status::Complete);
    assert_eq!(r.exit_code(), 0);
    assert!(r.problems.is_empty(), "{:?}", r.problems);
    assert_eq!(r.episodes.len(), 3);
    let n = u64::from(spec.samples);
    for (e, ep) in r.episodes.iter().enumerate() {
        assert_eq!(ep.samples, n);
        assert_eq!(ep.phantom_seed, 100 + e as u64);
        assert!(
            (ep.duration_s - (n as f64 + 1.0) * 0.1).abs() < 1e-9,
            "{}",
            ep.duration_s
        );
    }
    let count = |t: &str| r.channels.iter().find(|c| c.topic == t).unwrap().count;
    assert_eq!(count("/us/image"), 3 * n);
    assert_eq!(count("/us/quality"), 3 * n);
    assert_eq!(count("/us/episode"), 6);
    assert_eq!(
        r.channels
            .iter()
            .find(|c| c.topic == "/us/image")
            .unwrap()
            .schema,
        "foxglove.RawImage"
    );
    // Labels: acceptable when i % 3 == 0, i in 0..12 -> 4 per episode.
    assert_eq!(r.labels.acceptable, 12);
    assert_eq!(r.labels.not_acceptable, 24);
    // |fz| = 5 + i % 10 over i in 0..12: max 14 N.
    let f = r.force.as_ref().unwrap();
    assert!((f.max_normal_n - 14.0).abs() < 1e-12);
    let mean_fz: f64 = (0..12).map(|i| 5.0 + f64::from(i % 10)).sum::<f64>() / 12.0;
    assert!((f.mean_normal_n - mean_fz).abs() < 1e-9);
    assert!(f.max_force_n >= f.max_normal_n);
    // not executed when i % 7 == 0: i = 0, 7 -> 2 per episode.
    assert_eq!(r.actions.not_executed_as_asked, 6);
    let text = r.to_text();
    assert!(
        text.contains("foxglove.RawImage") && text.contains("reached"),
        "{text}"
    );
    let json = serde_json::to_value(&r).unwrap();
    assert_eq!(json["status"], "complete");
    assert_eq!(json["episodes"].as_array().unwrap().len(), 3);
}

#[test]
fn unfinished_file_is_read_up_to_its_last_flushed_chunk() {
    let dir = tempfile::tempdir().unwrap();
    let spec = spec();
    let path = dir.path().join("u.mcap");
    let mut w =
        us_log::LogWriter::create(&path, &synthetic::options(Compression::Zstd, 200_000)).unwrap();
    synthetic::write_episodes(&mut w, &spec, false).unwrap();
    w.flush().unwrap();
    // A writer that is never finished: what a crash leaves (no summary, no footer).
    std::mem::forget(w);
    let r = us_log::episodes::read_episodes_with_report(&path).unwrap();
    assert_eq!(r.report.messages, official_recovered_messages(&path));
    assert!(!r.report.has_footer);
    assert_eq!(r.report.problems[0].kind, ProblemKind::NoFooter);
    assert!(
        r.report.problems[0].message.contains("no footer"),
        "{:?}",
        r.report.problems
    );
    assert_eq!(r.episodes.len(), 3);
    assert_eq!(r.episodes[2].outcome, None);
    assert_eq!(r.episodes[2].n, spec.samples as usize);
    for i in 0..r.episodes[2].n {
        assert_sample_matches(&r.episodes[2], &spec, 2, i);
    }
    let report = us_log::inspect(&path).unwrap();
    assert_eq!(report.status, Status::Partial);
    assert_eq!(report.exit_code(), 2);
    assert_eq!(report.episodes[2].outcome, None);
}

#[test]
fn file_truncated_inside_a_chunk_keeps_the_chunks_before_it() {
    let dir = tempfile::tempdir().unwrap();
    let spec = spec();
    let path = write(dir.path(), "t.mcap", &spec, Compression::Zstd);
    let idx = chunks(&path);
    let cut = &idx[idx.len() / 2];
    let cut_at = cut.chunk_start_offset + cut.chunk_length / 2;
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..cut_at as usize]).unwrap();
    let r = us_log::episodes::read_episodes_with_report(&path).unwrap();
    // The official reader recovers the same messages (it stops inside the cut chunk too).
    assert_eq!(r.report.messages, official_recovered_messages(&path));
    let truncated = r
        .report
        .problems
        .iter()
        .find(|p| p.kind == ProblemKind::Truncated)
        .expect("a truncation problem");
    assert_eq!(truncated.offset, cut.chunk_start_offset);
    assert!(
        truncated
            .message
            .contains(&format!("chunk at offset {}", cut.chunk_start_offset)),
        "{}",
        truncated.message
    );
    // The summary indexes every chunk, the first (schemas and channels) included.
    assert_eq!(
        r.report.chunks_ok as usize,
        idx.len() / 2,
        "chunks before the cut"
    );
    // What was recovered is exactly the beginning of the recording.
    let mut total = 0;
    for (e, ep) in r.episodes.iter().enumerate() {
        for i in 0..ep.n {
            assert_sample_matches(ep, &spec, e as u32, i);
        }
        total += ep.n;
    }
    assert!(
        total > 0 && total < (spec.episodes * spec.samples) as usize,
        "{total}"
    );
    let report = us_log::inspect(&path).unwrap();
    assert_eq!(report.status, Status::Partial);
    assert!(report.to_text().contains("no footer"));
}

#[test]
fn flipped_bytes_name_the_chunk_and_the_rest_is_recovered() {
    let dir = tempfile::tempdir().unwrap();
    let spec = spec();
    let path = write(dir.path(), "f.mcap", &spec, Compression::Zstd);
    let idx = chunks(&path);
    let bad = &idx[3];
    let mut bytes = std::fs::read(&path).unwrap();
    let mid = (bad.chunk_start_offset + bad.chunk_length - 64) as usize;
    for b in &mut bytes[mid..mid + 16] {
        *b ^= 0x5a;
    }
    std::fs::write(&path, &bytes).unwrap();
    let r = us_log::episodes::read_episodes_with_report(&path).unwrap();
    // The official reader stops at the damaged chunk; this one goes on past it.
    assert!(r.report.messages > official_recovered_messages(&path));
    assert_eq!(r.report.chunks_bad, 1);
    assert_eq!(r.report.chunks_ok as usize, idx.len() - 1);
    let p = r
        .report
        .problems
        .iter()
        .find(|p| matches!(p.kind, ProblemKind::CrcMismatch | ProblemKind::BadChunk))
        .expect("the damaged chunk is reported");
    assert_eq!(p.offset, bad.chunk_start_offset);
    assert!(
        p.message
            .starts_with(&format!("chunk at offset {}", bad.chunk_start_offset)),
        "{}",
        p.message
    );
    // Samples of every other chunk survive; the last episode is whole.
    let last = &r.episodes[2];
    assert_eq!(last.n, spec.samples as usize);
    for i in 0..last.n {
        assert_sample_matches(last, &spec, 2, i);
    }
    let report = us_log::inspect(&path).unwrap();
    assert_eq!(report.status, Status::Partial);
    assert_eq!(report.damaged_chunks, 1);
}

#[test]
fn crc_mismatch_in_an_uncompressed_chunk_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let spec = SyntheticSpec {
        episodes: 1,
        samples: 8,
        ..spec()
    };
    let path = write(dir.path(), "c.mcap", &spec, Compression::None);
    let idx = chunks(&path);
    let bad = &idx[1];
    let mut bytes = std::fs::read(&path).unwrap();
    // Inside the image's pixels: still a valid message, only the CRC can tell.
    let mid = (bad.chunk_start_offset + bad.chunk_length / 2) as usize;
    bytes[mid] = if bytes[mid] == b'A' { b'B' } else { b'A' };
    std::fs::write(&path, &bytes).unwrap();
    let r = us_log::inspect(&path).unwrap();
    let p = r
        .problems
        .iter()
        .find(|p| p.kind == ProblemKind::CrcMismatch)
        .expect("CRC mismatch");
    assert!(
        p.message.contains("CRC mismatch")
            && p.message.contains(&bad.chunk_start_offset.to_string()),
        "{}",
        p.message
    );
}

#[test]
fn damaged_record_header_is_named_and_reading_resumes_at_the_next_chunk() {
    let dir = tempfile::tempdir().unwrap();
    let path = write(dir.path(), "h.mcap", &spec(), Compression::Zstd);
    let idx = chunks(&path);
    let mut bytes = std::fs::read(&path).unwrap();
    bytes[idx[4].chunk_start_offset as usize] = 0x42;
    std::fs::write(&path, &bytes).unwrap();
    let r = us_log::inspect(&path).unwrap();
    let p = r
        .problems
        .iter()
        .find(|p| p.kind == ProblemKind::BadRecord)
        .expect("bad record");
    assert_eq!(p.offset, idx[4].chunk_start_offset);
    assert!(p.message.contains("opcode 0x42"), "{}", p.message);
    // The summary's chunk index locates the chunk behind the broken opcode.
    assert_eq!(r.chunks as usize, idx.len());
    assert_eq!(r.status, Status::Partial);

    // Without a summary and with no intact chunk after the damage, the walk
    // stops there and says so.
    let last = idx.last().unwrap();
    let end = (last.chunk_start_offset + last.chunk_length) as usize;
    bytes[last.chunk_start_offset as usize] = 0x42;
    std::fs::write(&path, &bytes[..end]).unwrap();
    let r = us_log::inspect(&path).unwrap();
    let p = r
        .problems
        .iter()
        .find(|p| p.offset == last.chunk_start_offset)
        .expect("the damaged record");
    assert!(
        p.message.contains("opcode 0x42") && p.message.contains("nothing after it can be located"),
        "{}",
        p.message
    );
    // Without the index, the two chunks whose opcode is broken are lost.
    assert_eq!(r.chunks as usize, idx.len() - 2, "{:?}", r.problems);
}

#[test]
fn not_an_mcap_file_is_an_error_naming_the_magic() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("x.mcap");
    std::fs::write(&path, b"hello, this is not mcap").unwrap();
    let err = us_log::inspect(&path).unwrap_err();
    assert!(matches!(err, LogError::NotMcap(_)));
    assert!(err.to_string().contains("not an MCAP file"), "{err}");
    let err = us_log::read_episodes(dir.path().join("missing.mcap")).unwrap_err();
    assert!(err.to_string().contains("missing.mcap"), "{err}");
}

#[test]
fn header_only_file_is_unreadable() {
    let dir = tempfile::tempdir().unwrap();
    let path = write(dir.path(), "e.mcap", &spec(), Compression::Zstd);
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..30]).unwrap();
    let r = us_log::inspect(&path).unwrap();
    assert_eq!(r.status, Status::Unreadable);
    assert_eq!(r.exit_code(), 1);
    let err = us_log::read_episodes(&path).unwrap_err();
    assert!(err.to_string().contains("nothing readable"), "{err}");
}

#[test]
fn bad_writer_input_names_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("w.mcap");
    let mut w =
        us_log::LogWriter::create(&path, &synthetic::options(Compression::Zstd, 100_000)).unwrap();
    let s = synthetic::sample(&spec(), 0, 0);
    let sample = us_core::Sample {
        time_ns: 10,
        joints: [0.0; 6],
        joint_velocities: [0.0; 6],
        ..s.sample
    };
    let mut nan_wrench = sample;
    nan_wrench.wrench[2] = f64::NAN;
    let mk = |image: &'static [u8]| us_log::SampleView {
        time_ns: 10,
        sample: &sample,
        image,
        width: 224,
        height: 224,
        transforms: &[],
        action: s.action,
        quality: None,
    };
    let img: &'static [u8] = Box::leak(vec![0u8; 224 * 224].into_boxed_slice());
    let err = w.write_sample(&mk(img)).unwrap_err();
    assert!(err.to_string().contains("begin_episode"), "{err}");
    w.begin_episode(us_log::EpisodeStart {
        index: 0,
        time_ns: 5,
        phantom_seed: 1,
        start_position: s.sample.position,
        start_orientation: s.sample.orientation,
    })
    .unwrap();
    let err = w.write_sample(&mk(&img[..100])).unwrap_err();
    assert!(err.to_string().contains("expected width * height"), "{err}");
    let bad = us_log::SampleView {
        sample: &nan_wrench,
        ..mk(img)
    };
    let err = w.write_sample(&bad).unwrap_err();
    assert!(err.to_string().contains("wrench[2]"), "{err}");
    let mut bad = mk(img);
    bad.time_ns = 1;
    let err = w.write_sample(&bad).unwrap_err();
    assert!(err.to_string().contains("goes back in time"), "{err}");
    let mut bad = mk(img);
    bad.quality = Some(1.5);
    assert!(w
        .write_sample(&bad)
        .unwrap_err()
        .to_string()
        .contains("[0, 1]"));
    let err = Compression::parse("gzip").unwrap_err();
    assert!(err.to_string().contains("\"zstd\""), "{err}");
    w.write_sample(&mk(img)).unwrap();
    w.end_episode(20, "reached").unwrap();
    assert_eq!(w.finish().unwrap().samples, 1);
}

/// `/us/loop_latency`: declared only when asked for, validated against its schema, summarised
/// by inspect with the same percentiles as the session report; bad values are refused.
#[test]
fn loop_latency_is_logged_per_period_and_inspect_summarises_it() {
    let dir = tempfile::tempdir().unwrap();
    let spec = SyntheticSpec {
        episodes: 1,
        samples: 5,
        ..spec()
    };
    let latencies = [0.004, 0.012, 0.002, 0.030, 0.008];
    let write = |name: &str, loop_latency: bool| {
        let options = us_log::LogOptions {
            loop_latency,
            ..synthetic::options(Compression::Zstd, 200_000)
        };
        let path = dir.path().join(name);
        let mut w = us_log::LogWriter::create(&path, &options).unwrap();
        let first = synthetic::sample(&spec, 0, 0);
        w.begin_episode(us_log::EpisodeStart {
            index: 0,
            time_ns: synthetic::episode_start_ns(&spec, 0),
            phantom_seed: 7,
            start_position: first.sample.position,
            start_orientation: first.sample.orientation,
        })
        .unwrap();
        let mut result = Ok(());
        for (i, &l) in latencies.iter().enumerate() {
            let s = synthetic::sample(&spec, 0, i as u32);
            synthetic::write_sample(&mut w, &s, &synthetic::transforms(i as u32)).unwrap();
            result = result.and(w.write_loop_latency(s.sample.time_ns, 40 + i as u64, l));
        }
        (w, path, result)
    };
    let (mut w, path, result) = write("latency.mcap", true);
    result.unwrap();
    let t = synthetic::sample(&spec, 0, 4).sample.time_ns;
    for bad in [f64::NAN, -1e-3, f64::INFINITY] {
        let err = w.write_loop_latency(t, 50, bad).unwrap_err();
        assert!(
            err.to_string().contains("expected a finite number >= 0"),
            "{err}"
        );
    }
    w.end_episode(t + 1, "timeout").unwrap();
    w.finish().unwrap();

    let report = us_log::inspect(&path).unwrap();
    assert_eq!(report.status, Status::Complete, "{:?}", report.problems);
    let stats = report
        .loop_latency
        .expect("the latency channel is summarised");
    assert_eq!(stats, us_log::LatencyStats::of(&latencies));
    assert_eq!((stats.count, stats.p50_s, stats.max_s), (5, 0.008, 0.030));
    let text = report.to_text();
    assert!(
        text.contains("p50 8.00 ms, p99 30.00 ms, max 30.00 ms over 5 periods"),
        "{text}"
    );

    // The messages follow their embedded schema, one per period, at the observation's time.
    let bytes = std::fs::read(&path).unwrap();
    let mut periods = Vec::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        if m.channel.topic != schemas::LOOP_LATENCY.topic {
            continue;
        }
        let schema = m.channel.schema.as_ref().unwrap();
        assert_eq!(schema.name, "us.LoopLatency");
        let schema_json: serde_json::Value = serde_json::from_slice(&schema.data).unwrap();
        let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
        validate(&schema_json, &v, &m.channel.topic);
        periods.push(v["period"].as_u64().unwrap());
    }
    assert_eq!(periods, vec![40, 41, 42, 43, 44]);

    // A writer without the channel (offline recordings) refuses, naming the option.
    let (_, _, result) = write("plain.mcap", false);
    let err = result.unwrap_err();
    assert!(
        err.to_string().contains("LogOptions.loop_latency = false"),
        "{err}"
    );
}

/// Writes `spec` with the recording start `start` (`None`: the clock at creation).
fn write_started(path: &Path, spec: &SyntheticSpec, start: Option<u64>) {
    let options = us_log::LogOptions {
        start_time_ns: start,
        ..synthetic::options(Compression::Zstd, 200_000)
    };
    synthetic::write_synthetic(path, spec, &options).unwrap();
}

#[test]
fn log_times_are_the_wall_clock_start_plus_the_sim_time_messages_carry() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("now.mcap");
    let before = us_log::clock::now_ns();
    write_started(&path, &spec(), None);
    let after = us_log::clock::now_ns();
    let bytes = std::fs::read(&path).unwrap();
    // The start is recorded as metadata, in ns and as a UTC date.
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
    let index = summary
        .metadata_indexes
        .iter()
        .find(|m| m.name == schemas::RECORDING_METADATA_NAME)
        .expect("a us.recording metadata record");
    let meta = mcap::read::metadata(&bytes, index).unwrap().metadata;
    let start: u64 = meta[schemas::RECORDING_START_KEY].parse().unwrap();
    assert!(
        (before..=after).contains(&start),
        "{before} <= {start} <= {after}"
    );
    assert_eq!(
        meta[schemas::RECORDING_START_UTC_KEY],
        us_log::clock::utc_rfc3339(start)
    );
    // Foxglove's timeline is log time: now, not 1970.
    let stats = summary.stats.as_ref().unwrap();
    assert_eq!(
        stats.message_start_time,
        start + synthetic::episode_start_ns(&spec(), 0)
    );
    let mut n = 0;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        if m.channel.topic == schemas::EPISODE.topic {
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            let ts = &v["timestamp"];
            let sim = ts["sec"].as_u64().unwrap() * 1_000_000_000 + ts["nsec"].as_u64().unwrap();
            assert_eq!(m.log_time, start + sim);
            n += 1;
        }
    }
    assert_eq!(n, 2 * spec().episodes);
    // Readers give sim times back, the same as from a file with any other start.
    let pinned = dir.path().join("pinned.mcap");
    write_started(&pinned, &spec(), Some(synthetic::START_TIME_NS));
    let (a, b) = (
        us_log::read_episodes(&path).unwrap(),
        us_log::read_episodes(&pinned).unwrap(),
    );
    assert_eq!(a, b);
    assert_eq!(a[0].start_time_ns, synthetic::episode_start_ns(&spec(), 0));
    for (e, ep) in a.iter().enumerate() {
        for i in 0..ep.n {
            assert_sample_matches(ep, &spec(), e as u32, i);
        }
    }
    // inspect: the start as a UTC date, and sim times.
    let r = us_log::inspect(&path).unwrap();
    assert_eq!(r.status, Status::Complete, "{:?}", r.problems);
    assert_eq!(r.recording_start_ns, Some(start));
    let utc = us_log::clock::utc_rfc3339(start);
    assert_eq!(r.recording_start_utc.as_deref(), Some(utc.as_str()));
    assert!(
        r.to_text().contains(&format!("recorded {utc}")),
        "{}",
        r.to_text()
    );
    let first_s = synthetic::episode_start_ns(&spec(), 0) as f64 * 1e-9;
    assert_eq!(r.start_s, Some(first_s));
    assert_eq!(r.episodes[0].start_s, first_s);
    let again = us_log::inspect(&pinned).unwrap();
    assert_eq!((again.start_s, again.end_s), (r.start_s, r.end_s));
    assert_eq!(again.episodes, r.episodes);
}

#[test]
fn a_pinned_start_writes_the_same_bytes_and_a_damaged_start_shifts_no_sample() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b, c) = (
        dir.path().join("a.mcap"),
        dir.path().join("b.mcap"),
        dir.path().join("c.mcap"),
    );
    write_started(&a, &spec(), Some(1_700_000_000_000_000_000));
    std::thread::sleep(std::time::Duration::from_millis(5));
    write_started(&b, &spec(), Some(1_700_000_000_000_000_000));
    write_started(&c, &spec(), Some(1_700_000_000_000_000_001));
    let bytes = std::fs::read(&a).unwrap();
    assert_eq!(bytes, std::fs::read(&b).unwrap(), "same start, same bytes");
    assert_ne!(bytes, std::fs::read(&c).unwrap());
    // A start that does not parse (the metadata record is outside any CRC'd chunk): the
    // episodes keep the sim times their messages carry.
    let digits = b"1700000000000000000";
    let at = bytes
        .windows(digits.len())
        .position(|w| w == digits)
        .expect("the start in the metadata");
    let mut damaged = bytes.clone();
    damaged[at] = b'x';
    std::fs::write(&c, &damaged).unwrap();
    let r = us_log::episodes::read_episodes_with_report(&c).unwrap();
    assert_eq!(r.report.recording_start_ns, None);
    assert_eq!(r.episodes, us_log::read_episodes(&a).unwrap());
}
