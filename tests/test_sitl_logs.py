"""Log transfer (LOG_* messages) and MAVLink FTP of hexa-sitl."""

from __future__ import annotations

import struct
import time

from conftest import M

from sitl.params import ParamStore


def _make_log(c, seconds: float = 1.0) -> None:
    c.send_rc(1500, 1500, 1000, 1500)
    c.wait_sim(0.2)
    assert c.arm().result == M.MAV_RESULT_ACCEPTED
    c.wait_sim(seconds)
    assert c.disarm().result == M.MAV_RESULT_ACCEPTED
    c.wait_sim(0.2)


def _entries(c, timeout: float = 5.0) -> dict[int, object]:
    c.mav.log_request_list_send(1, 1, 0, 0xFFFF)
    out: dict[int, object] = {}
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        m = c.wait("LOG_ENTRY", timeout=1)
        if m is None:
            continue
        if m.num_logs == 0:
            return {}
        out[m.id] = m
        if len(out) == m.num_logs:
            break
    return out


def _download(c, log_id: int, ofs: int = 0, count: int = 0xFFFFFFFF, timeout=20.0) -> bytes:
    c.mav.log_request_data_send(1, 1, log_id, ofs, count)
    chunks: dict[int, bytes] = {}
    end = time.monotonic() + timeout
    want_end = None if count == 0xFFFFFFFF else ofs + count
    while time.monotonic() < end:
        m = c.conn.recv_match(type="LOG_DATA", blocking=True, timeout=1)
        if m is None:
            continue
        assert m.id == log_id
        if m.count:
            chunks[m.ofs] = bytes(m.data[: m.count])
        if m.count < 90 or (want_end is not None and m.ofs + m.count >= want_end):
            break
    data = b""
    for o in sorted(chunks):
        assert o == ofs + len(data), "gap in LOG_DATA"
        data += chunks[o]
    return data


def test_log_list_download_erase(sitl) -> None:
    c = sitl.client()
    assert _entries(c) == {}
    _make_log(c, 2.0)
    _make_log(c, 0.5)
    entries = _entries(c)
    assert sorted(entries) == [1, 2]
    files = {i: (sitl.state_dir / "logs" / f"{i:08d}.BIN").read_bytes() for i in (1, 2)}
    assert entries[1].size == len(files[1]) and entries[1].last_log_num == 2

    t = time.monotonic()
    data = _download(c, 1)
    rate = len(data) / (time.monotonic() - t)
    assert data == files[1]
    assert rate > 200e3, rate  # bytes/s over loopback, with a slow Python client
    # Ranges from any offset, the way a client fills gaps.
    assert _download(c, 1, 1000, 270) == files[1][1000:1270]
    assert _download(c, 1, 77, 13) == files[1][77:90]
    assert _download(c, 2, 0, 0xFFFFFFFF) == files[2]
    # Past the end: an empty chunk.
    c.mav.log_request_data_send(1, 1, 2, len(files[2]) + 500, 90)
    c.mav.log_request_end_send(1, 1)

    # Armed (no auto-disarm while the test waits on the wall clock): the log being
    # written is listed and served up to the request, and it grows; only erase is refused.
    assert c.param_set("DISARM_DELAY", 0, M.MAV_PARAM_TYPE_INT32).param_value == 0
    c.send_rc(1500, 1500, 1000, 1500)
    c.wait_sim(0.2)
    assert c.arm().result == M.MAV_RESULT_ACCEPTED
    c.texts.clear()
    first = _entries(c)
    c.wait_sim(0.5)
    later = _entries(c)
    assert sorted(later) == [1, 2, 3] and 0 < first[3].size < later[3].size
    assert (
        _download(c, 3, 0, later[3].size)
        == ((sitl.state_dir / "logs" / "00000003.BIN").read_bytes()[: later[3].size])
    )
    c.mav.log_erase_send(1, 1)
    assert c.wait_text("disarm first") is not None
    c.wait_sim(0.2)
    assert (sitl.state_dir / "logs" / "00000001.BIN").exists(), sitl.stderr()
    assert c.disarm().result == M.MAV_RESULT_ACCEPTED
    c.wait_sim(0.2)

    c.mav.log_erase_send(1, 1)
    assert c.wait_text("erased") is not None
    assert _entries(c) == {}


# -- MAVLink FTP ---------------------------------------------------------------------

HDR = struct.Struct("<HBBBBBBI")


class Ftp:
    def __init__(self, c) -> None:
        self.c = c
        self.seq = 0

    def request(
        self,
        opcode: int,
        session: int = 0,
        offset: int = 0,
        data: bytes = b"",
        size: int | None = None,
    ):
        self.seq += 1
        hdr = HDR.pack(
            self.seq, session, opcode, len(data) if size is None else size, 0, 0, 0, offset
        )
        payload = (hdr + data).ljust(251, b"\0")
        self.c.mav.file_transfer_protocol_send(0, 1, 1, payload)

    def reply(self, timeout: float = 5.0):
        m = self.c.wait("FILE_TRANSFER_PROTOCOL", timeout=timeout)
        assert m is not None
        p = bytes(m.payload)
        seq, session, opcode, size, req, burst, _, offset = HDR.unpack_from(p)
        return dict(
            seq=seq,
            session=session,
            opcode=opcode,
            size=size,
            req=req,
            burst=burst,
            offset=offset,
            data=p[12 : 12 + size],
        )

    def get(self, path: str, session: int = 3, burst: bool = True) -> bytes:
        self.request(4, session, data=path.encode())
        r = self.reply()
        assert r["opcode"] == 128, r
        size = struct.unpack("<I", r["data"][:4])[0]
        buf = bytearray()
        while len(buf) < size:
            self.request(15 if burst else 5, session, offset=len(buf), size=239)
            while True:
                r = self.reply()
                if r["opcode"] == 129:
                    assert r["data"][0] == 6  # EOF
                    break
                assert r["offset"] == len(buf)
                buf += r["data"]
                if not burst or r["burst"]:
                    break
        self.request(1, session)
        assert self.reply()["opcode"] == 128
        return bytes(buf)


def test_ftp_param_pck_and_logs(sitl) -> None:
    from MAVProxy.modules.lib.param_ftp import ftp_param_decode

    c = sitl.client()
    c.param_set("ATC_RAT_RLL_P", 0.125)
    ftp = Ftp(c)
    store = ParamStore()
    for path, with_defaults in (
        ("@PARAM/param.pck", False),
        ("@PARAM/param.pck?withdefaults=1", True),
    ):
        pdata = ftp_param_decode(ftp.get(path))
        assert pdata is not None
        values = {n.decode(): v for n, v, _ in pdata.params}
        assert set(values) == set(store.values)
        assert abs(values["ATC_RAT_RLL_P"] - 0.125) < 1e-7
        if with_defaults:
            d = {n.decode(): v for n, v, _ in pdata.defaults}
            assert abs(d["ATC_RAT_RLL_P"] - store["ATC_RAT_RLL_P"]) < 1e-6

    _make_log(c, 1.0)
    ftp.request(3, data=b"/APM/LOGS")
    r = ftp.reply()
    assert r["opcode"] == 128
    names = [e for e in r["data"].split(b"\0") if e]
    assert b"F00000001.BIN\t" in names[0]
    ftp.request(3, offset=len(names), data=b"/APM/LOGS")
    assert ftp.reply()["opcode"] == 129
    log = (sitl.state_dir / "logs" / "00000001.BIN").read_bytes()
    assert ftp.get("/APM/LOGS/00000001.BIN", session=5) == log
    assert ftp.get("/APM/LOGS/00000001.BIN", session=6, burst=False)[:5000] == log[:5000]
    # Missing files and unsupported opcodes are NAKed at once.
    ftp.request(4, 7, data=b"/APM/LOGS/nothing.BIN")
    assert ftp.reply(1.0)["opcode"] == 129
    for op in (6, 7, 8, 9, 10, 11, 12, 13, 16, 99):
        ftp.request(op, 1, data=b"/x")
        r = ftp.reply(1.0)
        assert r["opcode"] == 129 and r["req"] == op
    ftp.request(5, 200, size=10)
    assert ftp.reply(1.0)["data"][0] == 4  # invalid session
