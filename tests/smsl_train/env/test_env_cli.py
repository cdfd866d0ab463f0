"""``smsl-train render-env``: writes an MP4; bad arguments give a one-line error and exit 2."""

import cv2

from smsl_train.cli import main


def test_render_env_writes_an_mp4(tmp_path, capsys):
    out = tmp_path / "env.mp4"
    rc = main(
        [
            "render-env",
            "--out",
            str(out),
            "--num-envs",
            "2",
            "--envs",
            "0",
            "1",
            "--seconds",
            "0.06",
            "--width",
            "96",
            "--height",
            "72",
            "--terrain",
            "rough",
            "--skill",
            "biped",
        ]
    )
    assert rc == 0 and out.is_file()
    cap = cv2.VideoCapture(str(out))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 4 and int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)) == 192
    assert "wrote" in capsys.readouterr().out


def test_render_env_rejects_unknown_environment_indices(tmp_path, capsys):
    out = tmp_path / "env.mp4"
    rc = main(["render-env", "--out", str(out), "--num-envs", "2", "--envs", "5", "--seconds", "0.02"])
    err = capsys.readouterr().err
    assert rc == 2 and "error: env_ids [5]" in err and len(err.strip().splitlines()) == 1
    assert not list(tmp_path.iterdir())
