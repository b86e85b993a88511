"""The host firmware with a key (docs/protocol.md sections 8 and 9), against the Python codec.

``build/firmware/omnimpc-robot-host --key FILE`` must refuse key files as
``omnimpc.link.keys.load_key`` does, draw a new session nonce at every start,
answer a signed PING with a PONG and a SESSION that verify under the key in
``omnimpc.link.codec`` (an independent implementation's decoder with the
key), count an unsigned PING in SESSION.rx_unsigned and not answer it.  The
firmware is built with ``make`` when a C compiler is there; skipped otherwise.
"""

import os
import select
import shutil
import subprocess
import termios
import time
import tty
from pathlib import Path

import pytest

from omnimpc.link import codec, keys

ROOT = Path(__file__).resolve().parents[1]
HOST = ROOT / "build" / "firmware" / "omnimpc-robot-host"


@pytest.fixture(scope="module")
def firmware():
    if shutil.which("cc") is None or shutil.which("make") is None:
        pytest.skip("no C compiler")
    subprocess.run(["make", "-s", "build/firmware/omnimpc-robot-host"], cwd=ROOT, check=True)
    return HOST


class Robot:
    def __init__(self, firmware, key_path):
        self.proc = subprocess.Popen([str(firmware), "--port", "pty", "--key", str(key_path)],
                                     stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        r, _, _ = select.select([self.proc.stdout], [], [], 30)
        assert r, "no pty path"
        self.fd = os.open(self.proc.stdout.readline().strip(),
                          os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        tty.setraw(self.fd, termios.TCSANOW)

    def frames(self, dec, seconds):
        out, end = [], time.monotonic() + seconds
        while (now := time.monotonic()) < end:
            r, _, _ = select.select([self.fd], [], [], end - now)
            if r:
                try:
                    out += dec.feed(os.read(self.fd, 4096))
                except BlockingIOError:
                    pass
        return out

    def close(self):
        os.close(self.fd)
        self.proc.terminate()
        self.proc.wait(10)
        self.proc.stdout.close()


def handshake(robot, key, token, unsigned_pings=0):
    """(pong, session, the messages) of one signed PING, after ``unsigned_pings`` unsigned."""
    auth = codec.Auth(key, link_id=0)
    dec = codec.Decoder(auth)
    for i in range(unsigned_pings):
        os.write(robot.fd, codec.encode_ping(100 + i, token))
    dec.expect_session(token)
    got = []
    for seq in range(30):  # until answered (the robot may still be starting)
        os.write(robot.fd, codec.encode_ping(seq, token, auth=auth))
        got += robot.frames(dec, 0.1)
        pong = [m for m in got if isinstance(m, codec.Pong) and m.token == token]
        ses = [m for m in got if isinstance(m, codec.Session) and m.token == token]
        if pong and ses:
            return pong[0], ses[0], got, dec
    raise AssertionError("no PONG + SESSION")


def test_key_file_refused(firmware, tmp_path):
    path = tmp_path / "k.key"
    keys.generate_key_file(path)
    path.chmod(0o640)
    p = subprocess.run([str(firmware), "--port", "pty", "--key", str(path)],
                       capture_output=True, text=True, timeout=30)
    assert p.returncode == 2 and p.stdout == ""
    assert p.stderr.count("\n") == 1 and "mode 0640" in p.stderr and "chmod 600" in p.stderr
    path.chmod(0o600)
    path.write_bytes(path.read_bytes()[:31])
    p = subprocess.run([str(firmware), "--port", "pty", "--key", str(path)],
                       capture_output=True, text=True, timeout=30)
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and "exactly 32" in p.stderr


@pytest.mark.parametrize("kind", ["fifo", "symlink", "open_dir"])
def test_key_file_kinds_refused_as_load_key_does(firmware, tmp_path, kind):
    """A FIFO (must not hang), a symbolic link, a directory others may write: refused by
    the firmware with one line, as by omnimpc.link.keys.load_key (tests/test_link_auth.py)."""
    from test_link_auth import BAD_KEY_FILES

    make, why = {"fifo": BAD_KEY_FILES[0], "symlink": BAD_KEY_FILES[1],
                 "open_dir": BAD_KEY_FILES[2]}[kind]
    path = make(tmp_path)
    p = subprocess.run([str(firmware), "--port", "pty", "--key", str(path)],
                       capture_output=True, text=True, timeout=30)
    assert p.returncode == 2 and p.stdout == "" and p.stderr.count("\n") == 1, p.stderr
    assert why in p.stderr, p.stderr


def test_session_per_start(firmware, tmp_path):
    path = tmp_path / "k.key"
    keys.generate_key_file(path)
    key = keys.load_key(path)
    nonces = []
    for start in range(2):
        robot = Robot(firmware, path)
        try:
            pong, ses, got, dec = handshake(robot, key, 0x5E550000 + start, unsigned_pings=3)
            assert pong.version == 3 and pong.sig.verified and ses.sig.verified
            assert pong.sig.link_id == 1 and ses.seq == pong.seq + 1
            assert ses.rx_unsigned == 3 and ses.rx_bad_signature == 0 and ses.rx_stale == 0
            # the unsigned PINGs got no PONG: every PONG carries the signed PING's token
            assert all(m.token == 0x5E550000 + start for m in got if isinstance(m, codec.Pong))
            # the session's STATUS frames verify under the nonce just announced
            st = [m for m in robot.frames(dec, 0.3) if isinstance(m, codec.Status)]
            assert st and all(m.sig.verified for m in st)
            nonces.append(ses.nonce)
        finally:
            robot.close()
    assert nonces[0] != nonces[1]
