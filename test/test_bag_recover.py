"""SIGKILL-style truncation, recover, check, and fuzzed damage: only BagError subclasses escape."""

import shutil
import subprocess
import sys

import numpy as np
import pytest
from bag_fixtures import JOINT_TOPIC, WRENCH_TOPIC, write_demo_bag
from mcap.reader import make_reader

from lfd_nodes.bag import BagCorruptError, BagError, open_bag, read_joint_states, read_wrench
from lfd_nodes.bag import records as rec
from lfd_nodes.bag.tools import bag_info, check_bag, main, recover_bag

N = 150


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    folder = tmp_path_factory.mktemp("bags")
    out = {}
    for name, kwargs in (("unchunked", {}), ("chunked", {"chunk_size": 2048})):
        path = folder / f"{name}.mcap"
        write_demo_bag(path, n=N, seed=3, **kwargs)
        out[name] = path
    return out


def _record_offsets(buf):
    return [(offset, opcode, end) for offset, opcode, _, end in rec.iter_records(buf, 8, len(buf) - 8, "x")]


def _indexed_messages(path):
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        count = sum(1 for _ in reader.iter_messages())
    assert summary is not None and summary.statistics.message_count == count
    return count


def test_recover_of_complete_bag_loses_nothing(bags, tmp_path):
    result = recover_bag(bags["unchunked"], tmp_path / "r.mcap")
    assert result.exit_code == 0 and result.input_complete and result.messages == 2 * N
    assert _indexed_messages(result.output) == 2 * N
    assert open_bag(result.output).metadata["lfd_demo"]["rig"] == "ball_in_box"
    assert check_bag(result.output) == []


def test_recover_of_truncated_copies(bags, tmp_path):
    buf = bags["unchunked"].read_bytes()
    records = _record_offsets(buf)
    messages = [(o, e) for o, op, e in records if op == rec.MESSAGE]
    first_offset, first_end = messages[0]
    mid_offset, mid_end = messages[N]
    # (cut, expected messages, expected exit code)
    cases = [
        (mid_end, N + 1, 0),                     # SIGKILL between two records: nothing in the file lost
        (mid_offset + 5, N, 3),                  # inside the record prefix
        (mid_offset + 40, N, 3),                 # inside the message payload
        (first_offset + 30, 0, 1),               # before any complete message
        (len(buf) - 3, 2 * N, 0),                # magic cut: summary lost and rebuilt, every message kept
    ]
    for cut, expected, code in cases:
        src = tmp_path / f"cut_{cut}.mcap"
        src.write_bytes(buf[:cut])
        result = recover_bag(src, tmp_path / f"cut_{cut}.recovered.mcap")
        assert (result.messages, result.exit_code) == (expected, code), (cut, result)
        assert not result.input_complete
        assert _indexed_messages(result.output) == expected
        if expected:
            stamps, wrench, _ = read_wrench(result.output, WRENCH_TOPIC)
            reference = read_wrench(bags["unchunked"], WRENCH_TOPIC)
            np.testing.assert_array_equal(wrench, reference[1][: len(stamps)])
    nothing = tmp_path / "header_only.mcap"
    nothing.write_bytes(buf[:12])
    assert recover_bag(nothing, tmp_path / "h.mcap").exit_code == 1


def test_recover_chunked_truncation_keeps_complete_chunks(bags, tmp_path):
    buf = bags["chunked"].read_bytes()
    chunks = [(o, e) for o, op, e in _record_offsets(buf) if op == rec.CHUNK]
    assert len(chunks) > 3
    src = tmp_path / "cut.mcap"
    src.write_bytes(buf[: chunks[2][0] + 100])
    result = recover_bag(src, tmp_path / "out.mcap")
    assert result.exit_code == 3 and 0 < result.messages < 2 * N
    assert _indexed_messages(result.output) == result.messages
    _, names, pos, _, _ = read_joint_states(result.output, JOINT_TOPIC)
    np.testing.assert_array_equal(pos, read_joint_states(bags["chunked"], JOINT_TOPIC)[2][: len(pos)])


def test_cli_exit_codes_and_output(bags, tmp_path):
    buf = bags["unchunked"].read_bytes()
    cut = tmp_path / "killed.mcap"
    cut.write_bytes(buf[: len(buf) // 2])
    assert main(["recover", str(cut), str(tmp_path / "k.mcap")]) == 3
    assert main(["check", str(cut)]) == 2
    assert main(["check", str(tmp_path / "k.mcap")]) == 0
    assert main(["info", str(tmp_path / "k.mcap")]) == 0
    proc = subprocess.run([sys.executable, "-m", "lfd_nodes.bag", "info", str(bags["chunked"])], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0
    assert "geometry_msgs/msg/WrenchStamped" in proc.stdout and "1000.0 Hz" in proc.stdout and "rig: ball_in_box" in proc.stdout
    info = bag_info(cut)
    assert not info["complete"] and info["topics"][WRENCH_TOPIC]["count"] > 0


def _flip(buf, offset, bit=0):
    damaged = bytearray(buf)
    damaged[offset] ^= 1 << bit
    return bytes(damaged)


def test_check_names_a_flipped_chunk_byte(bags, tmp_path):
    buf = bags["chunked"].read_bytes()
    chunk_offset, _, _ = next(r for r in _record_offsets(buf) if r[1] == rec.CHUNK)
    bad = tmp_path / "flip.mcap"
    bad.write_bytes(_flip(buf, chunk_offset + 9 + 8 + 8 + 8 + 4 + 4 + 8 + 30))
    problems = check_bag(bad)
    assert problems[0].offset == chunk_offset and problems[0].record == "Chunk" and "CRC" in problems[0].message


def test_check_names_a_flipped_unchunked_message_byte(bags, tmp_path):
    buf = bags["unchunked"].read_bytes()
    records = _record_offsets(buf)
    message_offset = [o for o, op, _ in records if op == rec.MESSAGE][10]
    data_end = next(o for o, op, _ in records if op == rec.DATA_END)
    bad = tmp_path / "flip.mcap"
    bad.write_bytes(_flip(buf, message_offset + 9 + 22 + 30, bit=3))
    problems = check_bag(bad)
    assert [(p.offset, p.record) for p in problems] == [(data_end, "DataEnd")] and "CRC" in problems[0].message


def test_check_names_a_bad_chunk_index(bags, tmp_path):
    buf = bags["chunked"].read_bytes()
    with open(bags["chunked"], "rb") as f:
        summary = make_reader(f).get_summary()
    target = summary.chunk_indexes[1].chunk_start_offset
    index_offset = next(o for o, op, _ in _record_offsets(buf) if op == rec.CHUNK_INDEX and rec.parse_record(op, buf, o + 9, o + 9 + rec.RECORD_PREFIX.unpack_from(buf, o)[1], "x", o).chunk_start_offset == target)
    damaged = bytearray(buf)
    damaged[index_offset + 9 + 16:index_offset + 9 + 24] = (target + 1).to_bytes(8, "little")
    bad = tmp_path / "index.mcap"
    bad.write_bytes(bytes(damaged))
    problems = check_bag(bad)
    records = {(p.offset, p.record) for p in problems}
    assert (index_offset, "ChunkIndex") in records
    assert any("no Chunk record" in p.message for p in problems)


def test_check_accepts_valid_bags_and_flags_rclpy_padding(bags, tmp_path):
    assert check_bag(bags["unchunked"]) == [] and check_bag(bags["chunked"]) == []
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from lfd_nodes.bag import BagWriter

    msg = JointState()
    msg.name, msg.position = ["a"], [1.0]
    path = tmp_path / "padded.mcap"
    with BagWriter(path) as bag:
        bag.write(bag.add_topic("/js", "sensor_msgs/msg/JointState"), 1, serialize_message(msg))
    (problem,) = check_bag(path)
    assert problem.record == "Message" and "extra bytes" in problem.message


def _exercise(path):
    """Everything a user may call on a damaged file."""
    for fn in (
        lambda: open_bag(path),
        lambda: list(open_bag(path, allow_truncated=True).messages()),
        lambda: read_wrench(open_bag(path, allow_truncated=True), WRENCH_TOPIC),
        lambda: read_joint_states(path, JOINT_TOPIC, allow_truncated=True),
        lambda: check_bag(path),
        lambda: recover_bag(path, str(path) + ".out"),
        lambda: bag_info(path),
        lambda: list(open_bag(path, allow_truncated=True).decoded()),
    ):
        try:
            fn()
        except BagError:
            pass  # declared; anything else (struct.error, KeyError, ...) fails the test


@pytest.mark.parametrize("kind", ["unchunked", "chunked"])
def test_fuzzed_truncations_and_bit_flips_raise_only_bag_errors(bags, tmp_path, kind):
    rng = np.random.default_rng(20130)
    buf = bags[kind].read_bytes()
    for trial in range(12):
        path = tmp_path / f"fuzz_{trial}.mcap"
        if trial % 3 == 0:
            path.write_bytes(buf[: int(rng.integers(0, len(buf)))])
        else:
            damaged = bytearray(buf)
            for offset in rng.integers(0, len(buf), size=int(rng.integers(1, 4))):
                damaged[offset] ^= 1 << int(rng.integers(0, 8))
            path.write_bytes(bytes(damaged))
        _exercise(path)


def test_corrupt_length_field_is_refused_not_allocated(bags, tmp_path):
    buf = bytearray(bags["unchunked"].read_bytes())
    message_offset = next(o for o, op, _ in _record_offsets(bytes(buf)) if op == rec.MESSAGE)
    buf[message_offset + 1:message_offset + 9] = (2**40).to_bytes(8, "little")
    path = tmp_path / "huge.mcap"
    path.write_bytes(bytes(buf))
    with pytest.raises(BagCorruptError, match=f"Message record at byte {message_offset} claims"):
        list(open_bag(path).messages())
    result = recover_bag(path, tmp_path / "huge.out.mcap")
    assert result.exit_code == 1 and result.messages == 0
    shutil.copy(bags["unchunked"], tmp_path / "ok.mcap")
    assert check_bag(tmp_path / "ok.mcap") == []


def test_recover_never_overwrites_a_bag(bags, tmp_path, capsys):
    # an existing output is refused (the CLI's --force replaces it), the input is refused also
    # through a symlink or a hard link, and nothing is written when refused
    import os

    from lfd_nodes.bag.errors import BagUsageError

    buf = bags["unchunked"].read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(buf[: len(buf) // 2])
    precious = tmp_path / "precious.mcap"
    precious.write_bytes(buf)
    with pytest.raises(BagUsageError, match="precious.mcap already exists"):
        recover_bag(cut, precious)
    assert precious.read_bytes() == buf
    assert main(["recover", str(cut), str(precious)]) == 1 and "--force" in capsys.readouterr().err
    assert precious.read_bytes() == buf
    (tmp_path / "soft.mcap").symlink_to(cut)
    os.link(cut, tmp_path / "hard.mcap")
    for link in ("soft.mcap", "hard.mcap"):
        for force in (False, True):
            with pytest.raises(BagUsageError, match="is the input"):
                recover_bag(cut, tmp_path / link, force=force)
    assert cut.read_bytes() == buf[: len(buf) // 2]
    assert main(["recover", str(cut), str(precious), "--force"]) == 3
    assert _indexed_messages(precious) > 0 and not list(tmp_path.glob("*.partial-*"))


def test_recover_steps_over_a_chunk_that_fails_its_crc(bags, tmp_path):
    # one damaged chunk in the middle costs its own messages only (it used to cost the rest of the bag)
    buf = bytearray(bags["chunked"].read_bytes())
    chunks = [(o, e) for o, op, e in _record_offsets(bytes(buf)) if op == rec.CHUNK]
    assert len(chunks) > 3
    o, e = chunks[1]
    buf[e - 10] ^= 0xFF                                   # inside the chunk's records, not its length
    src = tmp_path / "flipped.mcap"
    src.write_bytes(bytes(buf))
    whole = recover_bag(bags["chunked"], tmp_path / "whole.mcap")
    result = recover_bag(src, tmp_path / "out.mcap")
    assert result.exit_code == 3 and "1 chunk(s) stepped over" in result.reason, result.reason
    assert result.bytes_lost == e - o
    in_chunk = whole.messages - result.messages
    assert 0 < in_chunk < whole.messages / len(chunks) * 2          # about one chunk's messages
    assert _indexed_messages(result.output) == result.messages and check_bag(result.output) == []


def test_info_on_a_damaged_or_recovered_bag_says_so(bags, tmp_path):
    from lfd_nodes.bag.tools import format_info

    buf = bytearray(bags["chunked"].read_bytes())
    chunks = [(o, e) for o, op, e in _record_offsets(bytes(buf)) if op == rec.CHUNK]
    buf[chunks[1][1] - 10] ^= 0xFF
    bad = tmp_path / "flipped.mcap"
    bad.write_bytes(bytes(buf))
    info = bag_info(bad)                       # it used to refuse the whole bag
    text = format_info(info)
    assert info["damaged"] and "Damaged:" in text and "CRC" in text and " - Hz" in text
    assert sum(t["count"] for t in info["topics"].values()) == info["messages"]
    recover_bag(bad, tmp_path / "r.mcap")
    assert "yes (written by recover:" in format_info(bag_info(tmp_path / "r.mcap"))
    whole = bytes(bags["chunked"].read_bytes())
    footerless = tmp_path / "nofooter.mcap"
    footerless.write_bytes(whole[: [o for o, op, e in _record_offsets(whole) if op == rec.DATA_END][0]])
    assert "every record is whole but the summary is missing" in format_info(bag_info(footerless))
