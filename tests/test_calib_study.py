"""calib fit / worker / report on the optuna storage: resume, interruption, bad input, shared
PostgreSQL study with a killed worker, the report in a real headless browser.

These use the analytic stand-in simulator (CALIB_SIMULATOR=analytic) so that they test the
study machinery in seconds; tests/test_calib_fit_dem.py runs the real DEM."""
import json
import os
import re
import signal
import subprocess
import time
import uuid

import cv2
import numpy as np
import pytest

from _calib_helpers import VIDEO, calib, one_line_error, popen
from conftest import chromium, require_service

TGT = ["--target", "repose_deg=30+-1", "--no-flow-opening", "0.013"]


def _study(db, name):
    import optuna
    return optuna.load_study(study_name=name, storage=f"sqlite:///{db}")


def test_fit_resumes_without_repeating(tmp_path):
    db = tmp_path / "s.db"
    r = calib(["fit", *TGT, "--storage", str(db), "--study", "s", "--trials", "4", "--scale", "quick",
               "--card-out", str(tmp_path / "c.json")], tmp_path, analytic=True)
    assert r.returncode == 0, r.stderr
    st = _study(db, "s")
    first = [(t.number, t.params) for t in st.trials]
    assert len(first) == 4
    r = calib(["fit", *TGT, "--storage", str(db), "--study", "s", "--trials", "4", "--scale", "quick"],
              tmp_path, analytic=True)
    assert r.returncode == 0 and "nothing to run" in r.stdout
    r = calib(["fit", *TGT, "--storage", str(db), "--study", "s", "--trials", "7", "--scale", "quick"],
              tmp_path, analytic=True)
    assert r.returncode == 0, r.stderr
    st = _study(db, "s")
    assert len(st.trials) == 7 and [(t.number, t.params) for t in st.trials[:4]] == first
    card = json.loads((tmp_path / "c.json").read_text())
    cal = card["provenance"]["calibration"]
    assert set(cal["fitted"]) == {"bond_tensile_N", "bond_shear_N", "friction", "kn_N_per_m", "ks_N_per_m"}
    assert cal["study"] == "s" and cal["code_version"] and cal["date"] and "note" in cal
    from dem.io.card import load_card
    c = load_card(str(tmp_path / "c.json"))     # what `dem anchor --card` loads
    assert c.data["contact"]["friction"] == pytest.approx(cal["fitted"]["friction"])
    assert os.path.exists(tmp_path / "s_frames" / "s" / "trial_0.png")   # beside the database
    # an existing study made with other targets is refused
    r = calib(["fit", "--target", "repose_deg=33+-1", "--storage", str(db), "--study", "s", "--scale", "quick"],
              tmp_path, analytic=True)
    assert "other targets" in one_line_error(r)


def test_fit_json_result_and_eta(tmp_path):
    """--json: stdout is the result alone (JSON); the progress lines, with their ETA, go to stderr."""
    r = calib(["fit", *TGT, "--storage", str(tmp_path / "s.db"), "--study", "s", "--trials", "3", "--scale", "quick",
               "--json", "--card-out", str(tmp_path / "c.json")], tmp_path, analytic=True)
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout)
    assert res["study"] == "s" and res["trials_finished"] == 3 and res["interrupted"] is False
    assert res["card_out"] == str(tmp_path / "c.json") and os.path.exists(res["card_out"])
    st = _study(tmp_path / "s.db", "s")
    assert res["best"]["trial"] == st.best_trial.number and res["best"]["params"] == st.best_trial.params
    etas = re.findall(r"(\d+)/3 finished; \d+ s elapsed, ETA ~?(\d+) s", r.stderr)
    assert [int(k) for k, _ in etas] == [1, 2, 3] and etas[-1][1] == "0"


def test_interrupted_fit_keeps_finished_trials(tmp_path):
    db = tmp_path / "s.db"
    # a budget the fit cannot finish before the signal, even when a loaded machine slows the polling
    p = popen(["fit", *TGT, "--storage", str(db), "--study", "s", "--trials", "100000", "--timeout", "300",
               "--scale", "quick"], tmp_path, {"CALIB_ANALYTIC_SLEEP": "0.4"})
    time.sleep(0.5)
    deadline = time.time() + 60
    while time.time() < deadline:
        try:
            if sum(t.state.name == "COMPLETE" for t in _study(db, "s").trials) >= 3:
                break
        except Exception:
            pass
        time.sleep(0.2)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert "resume" in err
    done = [t for t in _study(db, "s").trials if t.state.name == "COMPLETE"]
    assert len(done) >= 3
    r = calib(["fit", *TGT, "--storage", str(db), "--study", "s", "--trials", str(len(done) + 2), "--scale", "quick"],
              tmp_path, analytic=True)
    assert r.returncode == 0, r.stderr
    st = _study(db, "s")
    assert sum(t.state.name == "COMPLETE" for t in st.trials) == len(done) + 2
    assert all(st.trials[t.number].params == t.params for t in done)


def _write_video(path, frames, fps=20):
    h, w = frames[0].shape[:2]
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
    for f in frames:
        vw.write(f)
    vw.release()


def test_bad_input_one_line_errors(tmp_path):
    (tmp_path / "empty.mp4").write_bytes(b"")
    (tmp_path / "corrupt.mp4").write_bytes(os.urandom(5000))
    still = np.full((120, 160, 3), 230, np.uint8)
    still[100:] = 110
    _write_video(tmp_path / "static.mp4", [still] * 15)                       # nothing flows, no pile
    cases = [
        (["--video", str(tmp_path / "empty.mp4")], "empty"),
        (["--video", str(tmp_path / "corrupt.mp4")], ""),
        (["--video", str(tmp_path / "static.mp4")], "flow"),
        (["--video", str(tmp_path / "missing.mp4")], ""),
        (["--target", "repose_deg=30", "--no-flow-opening", "0.05"], "contradictory"),
        (["--target", "repose_deg=30", "--target", "repose_deg=31"], "contradictory"),
        (["--target", "repose_deg=30", "--storage", "postgresql://u:secret@127.0.0.1:9/none"], "unreachable"),
        (["--target", "repose_deg=30", "--storage", str(tmp_path / "nodir" / "x.db")], "does not exist"),
        (["--target", "repose_deg=30", "--flow-votes", "4"], "--flow-votes must be an odd number >= 1"),
    ]
    for args, msg in cases:
        r = calib(["fit", *args, "--scale", "quick", "--trials", "1"], tmp_path, analytic=True, timeout=120)
        line = one_line_error(r)
        assert msg in line, (args, line)
        assert "secret" not in line
    r = calib(["report", "--storage", str(tmp_path / "none.db"), "--out", str(tmp_path / "r")], tmp_path)
    assert "does not exist" in one_line_error(r)


def _pg_url():
    url = os.environ.get("CALIB_TEST_PG_URL")
    if not url:
        require_service("PostgreSQL test: CALIB_TEST_PG_URL is not set (.ci/run starts a server and sets it)")
    try:
        import sqlalchemy as sa
        e = sa.create_engine(url)
        with e.connect():
            pass
        e.dispose()
    except ModuleNotFoundError as exc:
        require_service(f"PostgreSQL test: driver missing ({exc.name}); pip install 'psycopg[binary]'")
    except Exception as exc:
        require_service(f"PostgreSQL test: server at CALIB_TEST_PG_URL unreachable ({str(exc)[:80]})")
    return url


def test_postgres_two_workers_one_killed(tmp_path):
    url = _pg_url()
    import optuna
    name = "t-" + uuid.uuid4().hex[:10]
    hb = ["--heartbeat", "1", "--grace", "3"]
    r = calib(["fit", *TGT, "--storage", url, "--study", name, "--trials", "2", "--scale", "quick", *hb],
              tmp_path, analytic=True)
    assert r.returncode == 0, r.stderr
    env = {"CALIB_ANALYTIC_SLEEP": "1.0", "CALIB_FRAMES_DIR": str(tmp_path / "frames")}
    a = popen(["worker", "--storage", url, "--study", name, "--trials", "12", *hb], tmp_path, env)
    b = popen(["worker", "--storage", url, "--study", name, "--trials", "12", *hb], tmp_path, env)
    st = optuna.load_study(study_name=name, storage=url)
    deadline = time.time() + 90
    killed_trial = None
    while time.time() < deadline and killed_trial is None:
        trials = st.get_trials(deepcopy=False)
        mine_done = [t for t in trials if t.state.name == "COMPLETE" and t.user_attrs.get("pid") == a.pid]
        running = [t for t in trials if t.state.name == "RUNNING" and t.user_attrs.get("pid") == a.pid]
        if mine_done and running:
            killed_trial = running[0].number
            done_before = {t.number: t.params for t in trials if t.state.name == "COMPLETE"}
            os.kill(a.pid, signal.SIGKILL)
        time.sleep(0.1)
    assert killed_trial is not None, "worker A never ran a trial"
    a.wait(timeout=30)
    out, err = b.communicate(timeout=180)
    assert b.returncode == 0, err
    trials = optuna.load_study(study_name=name, storage=url).get_trials(deepcopy=False)
    complete = [t for t in trials if t.state.name == "COMPLETE"]
    assert len(complete) >= 12
    for n, p in done_before.items():                    # no finished trial was lost
        assert trials[n].state.name == "COMPLETE" and trials[n].params == p
    assert trials[killed_trial].state.name == "FAIL"     # failed by the heartbeat check ...
    retried = [t for t in complete if t.system_attrs.get("failed_trial") == killed_trial]
    assert retried and retried[0].params == trials[killed_trial].params   # ... and retried
    # a report reads the shared study
    r = calib(["report", "--storage", url, "--study", name, "--out", str(tmp_path / "rep")], tmp_path)
    assert r.returncode == 0, r.stderr


def test_report_in_headless_browser(tmp_path):
    browser = chromium("report browser test")
    db = tmp_path / "s.db"
    r = calib(["fit", *TGT, "--video", VIDEO, "--storage", str(db), "--study", "s", "--trials", "12",
               "--scale", "quick"], tmp_path, analytic=True, timeout=300)
    assert r.returncode == 0, r.stderr
    out = tmp_path / "rep"
    r = calib(["report", "--storage", str(db), "--out", str(out)], tmp_path)
    assert r.returncode == 0, r.stderr
    page = (out / "index.html").read_text()
    for section in ("Filmed and best simulated", "Targets and achieved", "Filmed and simulated discharge",
                    "Input card and fitted card", "Optimisation history", "Parameter importance",
                    "Each parameter against the objective", "meet the targets", "extra measurement",
                    "All trials", "Trial counts"):
        assert section in page
    for fig in ("discharge.png", "slices.png"):
        assert f"src='{fig}'" in page
    # the trial table has a row per trial; the card table one per searched parameter
    assert len(re.findall(r"<tr(?: class='warn')?><td>\d+</td><td>complete</td>", page)) == 12
    cards = page.split("id='cards'")[1].split("</table>")[0]
    assert cards.count("<tr><td>") == 5 and "friction" in cards
    refs = re.findall(r"(?:src|href)='([^']+)'", page)
    assert refs
    for ref in refs:                                    # no broken links, nothing external
        assert "://" not in ref
        if not ref.startswith("#"):
            assert (out / ref).exists(), ref
        else:
            assert f"id='{ref[1:]}'" in page, ref
    n_img = len(re.findall(r"<img ", page))
    assert n_img >= 5
    prof = tmp_path / "chrome-profile"
    cmd = [browser, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
           "--disable-component-update", "--disable-sync", "--no-first-run", f"--user-data-dir={prof}",
           "--virtual-time-budget=5000", "--dump-dom", (out / "index.html").as_uri()]
    dom = subprocess.run(cmd, capture_output=True, text=True, timeout=120).stdout
    assert "Calibration report" in dom
    m = re.search(r'data-images-ok="(\d+)"', dom)
    assert m, dom[:500]
    assert int(m.group(1)) == n_img and 'data-images-broken="0"' in dom
    shot = tmp_path / "shot.png"
    subprocess.run([*cmd[:-2], f"--screenshot={shot}", "--window-size=1200,1600", (out / "index.html").as_uri()],
                   capture_output=True, timeout=120)
    img = cv2.imread(str(shot))
    assert img is not None and img.std() > 5


@pytest.mark.parametrize("sampler", ["cmaes", "random"])
def test_other_samplers(tmp_path, sampler):
    if sampler == "cmaes":
        try:
            import cmaes  # noqa: F401  (a declared dependency: under CI its absence fails)
        except ImportError:
            require_service("cmaes is not installed (pip install -e .)")
    r = calib(["fit", *TGT, "--storage", str(tmp_path / "s.db"), "--study", "s", "--trials", "6",
               "--scale", "quick", "--sampler", sampler], tmp_path, analytic=True)
    assert r.returncode == 0, r.stderr
    assert "6 finished trials" in r.stdout


_FIXED = ["--param", "bond_tensile_N=fixed", "--param", "bond_shear_N=fixed", "--param", "kn_N_per_m=fixed",
          "--param", "ks_N_per_m=fixed"]


def _analytic_friction_for(angle_deg):
    """The friction at which the analytic stand-in (calib.fit.trial._analytic) gives ``angle_deg``
    on the seed card (bonds 2e-4 N, kn 1e4 N/m, rolling 0.3)."""
    import math
    bond = math.log10(2e-4) + 0.5 * math.log10(2e-4)
    return (angle_deg - 18.0 - 2.0 * (bond + 6.0) - 20.0 * 0.3) / 14.0


def test_analytic_fit_recovers_its_known_friction(tmp_path):
    """One free parameter with a known answer: the fit finds the friction that gives the target
    angle (within the angle tolerance's share of it) and the card says it is pinned."""
    truth = _analytic_friction_for(30.0)
    r = calib(["fit", "--target", "repose_deg=30+-0.5", "--no-flow-opening", "0.013", *_FIXED,
               "--param", "friction=0.1:1.2", "--trials", "20", "--scale", "quick", "--no-reach-check", "--json",
               "--storage", str(tmp_path / "s.db"), "--study", "s", "--card-out", str(tmp_path / "c.json")],
              tmp_path, analytic=True)
    assert r.returncode == 0, r.stderr
    best = json.loads(r.stdout)["best"]
    assert best["meets_targets"] and abs(best["params"]["friction"] - truth) < 0.5 / 14.0
    ident = json.loads((tmp_path / "c.json").read_text())["provenance"]["calibration"]["identified"]
    f = ident["params"]["friction"]
    assert ident["ok"] and f["pinned"] and f["lo"] < truth < f["hi"]


def test_analytic_trade_off_is_reported_as_not_pinned(tmp_path):
    """Friction and rolling resistance trade against each other in the stand-in (14 and 20 deg
    per unit): whatever corner the sampler settles in, neither is pinned, and the report says so."""
    r = calib(["fit", "--target", "repose_deg=30+-0.5", "--no-flow-opening", "0.013", *_FIXED, "--rolling",
               "--trials", "30", "--scale", "quick", "--no-reach-check", "--storage", str(tmp_path / "s.db"),
               "--study", "s", "--card-out", str(tmp_path / "c.json")], tmp_path, analytic=True)
    assert r.returncode == 0, r.stderr
    cal = json.loads((tmp_path / "c.json").read_text())["provenance"]["calibration"]
    ident = cal["identified"]
    assert ident["ok"] and not ident["params"]["friction"]["pinned"]
    assert not ident["params"]["rolling_friction"]["pinned"]
    # the friction that makes 30 deg with no rolling resistance is inside the identified range
    assert ident["params"]["friction"]["hi"] >= 0.97 * _analytic_friction_for(30.0 + 20.0 * 0.3) > 0.7
    r = calib(["report", "--storage", str(tmp_path / "s.db"), "--out", str(tmp_path / "rep")], tmp_path)
    assert r.returncode == 0, r.stderr
    page = (tmp_path / "rep" / "index.html").read_text()
    sec = page.split("id='identified'")[1].split("</table>")[0]
    assert sec.count("not pinned") == 2


def test_fit_refuses_a_charge_the_film_contradicts(tmp_path):
    r = calib(["fit", "--video", VIDEO, "--no-flow-opening", "0.013", "--scale", "quick", "--trials", "2",
               "--charge-mass-kg", "5", "--storage", str(tmp_path / "s.db")], tmp_path, analytic=True)
    msg = one_line_error(r)
    assert r.returncode == 2 and "--charge-mass-kg 5 kg" in msg and "Beverloo" in msg
    assert not (tmp_path / "s.db").exists()


def test_fit_refuses_a_film_with_no_visible_pile(tmp_path):
    """A film in which grains fall but no pile is seen (e.g. the floor out of view): one line
    naming the missing pile, exit 2, no study left behind."""
    path = str(tmp_path / "nopile.avi")
    w = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (320, 240))
    rng = np.random.default_rng(0)
    base = np.full((240, 320, 3), 200, np.uint8)
    base[200:] = 120                                            # the floor
    for k in range(40):
        fr = base.copy()
        if 10 <= k < 30:                                        # a stream crossing the frame, gone by the end
            y = 20 + 8 * (k - 10)
            fr[y:y + 30, 150:170] = 40
        fr = np.clip(fr.astype(int) + rng.integers(-2, 3, fr.shape), 0, 255).astype(np.uint8)
        w.write(fr)
    w.release()
    r = calib(["fit", "--video", path, "--scale", "quick", "--trials", "1", "--storage", str(tmp_path / "s.db")],
              tmp_path, analytic=True)
    msg = one_line_error(r)
    assert r.returncode == 2 and "no pile found" in msg, msg
    assert not (tmp_path / "s.db").exists()
