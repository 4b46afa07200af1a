"""The ATI Net F/T backend: the RDT and calibration codecs, the host driver against the simulated
box on 127.0.0.1 (readings, tare, counts check, every datagram fault, a status fault, no box),
and hardware in the loop with the Net F/T (stepped clock): the push ends at the wall, and every
F/T fault ends in its safety stop."""
import json
import socket
import time

import numpy as np
import pytest

from hw_bridge import ati, netft
from hw_bridge.backends import FtBackend
from hw_bridge.clock import MonotonicClock
from hw_bridge.errors import ConfigError, FrameError, ReplyTimeout
from hw_bridge.faults import stop_causes
from hw_bridge.hil import default_wall_at_m, run_once
from hw_bridge.netft_client import DatagramFault, NetFtClient, NetFtMode
from hw_bridge.sim.netft import SimNetFt
from repeat_feeding.cli import main


def test_rdt_request_and_record_round_trip_big_endian():
    b = netft.encode_request(netft.RdtCommand.START_REALTIME, 1)
    assert b == bytes([0x12, 0x34, 0x00, 0x02, 0, 0, 0, 1])
    assert netft.decode_request(b) == (netft.RdtCommand.START_REALTIME, 1)
    r = netft.encode_record(7, 70000, 0, [1, -2, 3_000_000, -4, 5, -6])
    assert len(r) == netft.RECORD_SIZE and r[:4] == bytes([0, 0, 0, 7])
    rec = netft.decode_record(r)
    assert (rec.rdt_sequence, rec.ft_sequence, rec.status) == (7, 70000, 0)
    assert rec.counts.tolist() == [1, -2, 3_000_000, -4, 5, -6]


@pytest.mark.parametrize("data, why", [(bytes(35), "35 bytes"), (bytes(37), "37 bytes")])
def test_a_record_of_the_wrong_size_is_a_frame_error(data, why):
    with pytest.raises(FrameError, match=why):
        netft.decode_record(data)


def test_a_request_with_a_bad_header_or_command_is_a_frame_error():
    with pytest.raises(FrameError, match="header"):
        netft.decode_request(bytes([0x43, 0x21, 0, 2, 0, 0, 0, 1]))
    with pytest.raises(FrameError, match="unknown RDT command"):
        netft.decode_request(bytes([0x12, 0x34, 0, 9, 0, 0, 0, 1]))


def test_the_calibration_reply_gives_the_counts_and_refuses_other_units():
    assert netft.decode_calinfo_reply(netft.encode_calinfo_reply(1_000_000, 1_000_000_000)) == (1_000_000, 1_000_000_000)
    with pytest.raises(FrameError, match="N m"):
        netft.decode_calinfo_reply(netft.encode_calinfo_reply(1_000_000, 1_000_000_000, force_unit=1))
    assert netft.is_calinfo_request(netft.encode_calinfo_request())


@pytest.fixture
def box():
    clk = MonotonicClock()
    wrench = {"w": np.array([0.5, -0.2, 2.0, 0.01, 0.0, -0.02])}
    b = SimNetFt(lambda t: wrench["w"], now=clk.now, seed=1).start()
    yield b, clk, wrench
    b.stop()


def _client(box, **kw):
    b, clk, _ = box
    return NetFtClient(("127.0.0.1", b.udp_port), clk, calinfo_port=b.tcp_port, **kw)


def test_counts_from_the_box_then_a_tared_reading_of_a_known_wrench(box):
    b, _, wrench = box
    c = _client(box)
    try:
        assert c.check_counts() == (b.cpf, b.cpt)
        c.tare(n=30)
        wrench["w"] = wrench["w"] + np.array([1.0, 0.0, -3.0, 0.0, 0.05, 0.0])
        r = c.read_blocking(0.2)
        assert r.wrench == pytest.approx([1.0, 0.0, -3.0, 0.0, 0.05, 0.0], abs=0.01)
        assert r.status == 0 and c.error is None and c.lost == 0
    finally:
        c.close()


def test_configured_counts_that_differ_from_the_box_are_refused(box):
    c = _client(box, counts_per_force=123, counts_per_torque=456)
    try:
        with pytest.raises(ConfigError, match="differ"):
            c.check_counts()
    finally:
        c.close()


@pytest.mark.parametrize("mode", list(NetFtMode))
def test_one_reading_per_cycle_in_both_modes(box, mode):
    c = _client(box, mode=mode)
    try:
        c.check_counts()
        got = 0
        for _ in range(50):
            c.request()
            got += c.wait(0.01)
            time.sleep(0.002)
        assert got >= 48 and c.error is None
        assert c.latest is not None and c.latest.seq >= 48
    finally:
        c.close()


@pytest.mark.parametrize("fault, error", [("duplicate", "RDT sequence"), ("reorder", "RDT sequence"),
                                          ("corrupt", "35 bytes"), ("drop", None), ("delay", None)])
def test_datagram_faults_are_sticky_errors_or_silence(box, fault, error):
    c = _client(box)
    try:
        c.check_counts()
        for _ in range(5):
            c.read_blocking(0.2)
        c.fault = DatagramFault(fault, c.clock.now())
        answered = 0
        for _ in range(20):
            c.request()
            answered += c.wait(0.005)
        if error is None:  # lost or late: no protocol error, and the newest sample ages
            assert c.error is None
            assert c.clock.now() - c.latest.t_s > 0.025
        else:
            assert c.error is not None and error in c.error
    finally:
        c.close()


def test_a_status_word_from_the_box_is_a_device_fault(box):
    b, _, _ = box
    c = _client(box)
    try:
        c.check_counts()
        b.status = 0x8000_0001
        r = c.read_blocking(0.2)
        assert r.status & ati.STATUS_FAULT_MASK and c.device_status == 0x8000_0001
    finally:
        c.close()


def test_no_box_at_the_address_times_out_clearly():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # nothing listens there now
    c = NetFtClient(("127.0.0.1", port), MonotonicClock(), calinfo_port=port)
    try:
        with pytest.raises(ReplyTimeout, match=f"127.0.0.1:{port}"):
            c.read_blocking(0.05)
        with pytest.raises(ReplyTimeout, match="calibration query"):
            c.check_counts(timeout_s=0.2)
    finally:
        c.close()


def test_the_box_stops_its_threads_by_itself():
    b = SimNetFt(lambda t: np.zeros(6), lifetime_s=0.05).start()
    time.sleep(0.3)
    assert not any(t.is_alive() for t in b._threads)
    b.stop()


def test_hil_push_with_the_net_ft_ends_at_the_wall(kinova_push):
    # stepped clock (the box answers over UDP in real time, on the clock's time): the real-time
    # figures are python -m hw_bridge.bench's, not a test's
    robot, plan, traj = kinova_push
    run = run_once(robot, plan, traj, wall_at_m=default_wall_at_m(robot, plan), ft_backend=FtBackend.NETFT)
    r = run.result
    assert not r.safety_stops, r.safety_stop_records()
    assert [p["phase_name"] for p in r.phase_stops] == ["push"]
    assert r.phase_stops[0]["force_n"] >= plan.phases[1].end_force_n


@pytest.mark.parametrize("fault", ["drop", "delay", "duplicate", "corrupt", "reorder", "ft_stuck", "ft_silence",
                                   "force_spike"])
def test_hil_every_net_ft_fault_ends_in_its_safety_stop(kinova_push, fault):
    robot, plan, traj = kinova_push
    run = run_once(robot, plan, traj, fault=fault, fault_at_s=0.1, max_duration_s=3.0,
                   wall_at_m=default_wall_at_m(robot, plan), ft_backend=FtBackend.NETFT)
    r = run.result
    assert r.safety_stops, f"{fault}: no safety stop"
    assert r.safety_stops[0]["cause"] in stop_causes(fault, FtBackend.NETFT), r.safety_stop_records()
    assert run.checks["after_fault"] and run.checks["within_window"], run.checks
    if fault == "force_spike":
        assert run.stop_latency_ms is not None and run.stop_latency_ms < 50.0


def test_hil_cli_with_the_net_ft_reports_its_link_and_the_fault(capsys):
    rc = main(["hil", "--robot", "kinova_gen3_7dof", "--skill", "push_pos_x", "--ft", "netft", "--faults", "duplicate",
               "--fault-at", "0.1", "--clock", "sim", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert out["ft"] == "netft"
    assert [(s["fault"], s["cause"]) for s in out["safety_stops"]][:1] == [("duplicate", "protocol")]
    assert rc == (0 if out["ok"] else 1)


def test_a_net_ft_session_logs_every_datagram_and_replay_rebuilds_each_reading_from_them(kinova_push, tmp_path, capsys):
    # the Net F/T's records are not on the CAN bus: the session logs each datagram the decoder
    # saw (after the link fault) and each request, and the replay feeds them through the
    # bridge's own Net F/T client: every force the bridge used, and the corrupt record's error
    from hw_bridge.records import NETFT_FILE
    from hw_bridge.replay import replay

    robot, plan, traj = kinova_push
    run = run_once(robot, plan, traj, fault="corrupt", fault_at_s=0.1, max_duration_s=3.0,
                   wall_at_m=default_wall_at_m(robot, plan), ft_backend=FtBackend.NETFT, log_dir=tmp_path / "corrupt")
    assert run.result.safety_stops
    lines = (tmp_path / "corrupt" / NETFT_FILE).read_text().splitlines()
    assert {json.loads(x)["dir"] for x in lines} == {"rx", "tx"}
    rep = replay(tmp_path / "corrupt")
    assert rep.same and rep.ft_link == "netft" and rep.netft_datagrams == len(lines)
    assert rep.ft_readings_in_log >= rep.ft_seq_max > 20 and not rep.ft_mismatches and rep.ft_log_complete
    assert rep.ft_error_from_log  # the corrupt record's error, the same as the bridge's (else a mismatch)
    assert rep.can_log_complete is None  # the CAN log holds the utensil's frames only
    assert main(["replay", str(tmp_path / "corrupt")]) == 0
    text = capsys.readouterr().out
    assert "same decisions at the same cycles" in text and "Net F/T log:" in text and "every reading" in text
    # a force that is not the one the box sent is found
    cyc = tmp_path / "corrupt" / "cycles.jsonl"
    rows = cyc.read_text().splitlines()
    k = next(i for i, r in enumerate(rows) if json.loads(r)["inputs"]["ft_seq"] > 10)
    bad = json.loads(rows[k])
    bad["inputs"]["force_n"] += 1.0
    rows[k] = json.dumps(bad)
    cyc.write_text("\n".join(rows) + "\n")
    rep = replay(tmp_path / "corrupt")
    assert rep.ft_mismatches and rep.ft_log_complete is False
