"""The run as a movie (fvcell/movie.py): `fvcell run` writes movie.gif from its field frames, one movie
frame per field frame in time order; `fvcell movie RUN` remakes it; MP4 only where ffmpeg is."""
import pytest
from matplotlib import animation
from PIL import Image

import fvcell
from fvcell import movie, output
from fvcell.cli import main


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("movie") / "run"
    fvcell.run("paper-uniform", cells=300, t_end=0.006, dt=1e-3, rtol=0, output_every=2, out=out)   # fixed steps
    return out


def test_run_writes_a_movie_with_one_frame_per_field_frame(run_dir):
    listed = movie.frames(run_dir)
    assert [round(t, 9) for t, _ in listed] == [0.0, 0.002, 0.004, 0.006]
    gif = Image.open(run_dir / "movie.gif")
    assert gif.n_frames == 4 and gif.size == (768, 280)
    assert run_dir / "movie.gif" in output.run_files(run_dir)   # --overwrite removes it with the run


def test_a_run_with_only_its_first_and_last_frame_gets_no_movie(tmp_path):
    fvcell.run("paper-uniform", cells=300, t_end=0.002, dt=1e-3, rtol=0, out=tmp_path / "r", figures=False)
    assert len(movie.frames(tmp_path / "r")) == 2
    assert movie.run_movie(tmp_path / "r") is None and not (tmp_path / "r" / "movie.gif").exists()


def test_movie_command_remakes_it_and_refuses_what_it_cannot_write(run_dir, tmp_path, capsys):
    out = tmp_path / "two.gif"
    assert main(["movie", str(run_dir), "--max-frames", "2", "--out", str(out)]) == 0
    assert Image.open(out).n_frames == 2 and "2 frames" in capsys.readouterr().out
    assert main(["movie", str(tmp_path)]) == 2
    assert "no fields.pvd" in capsys.readouterr().err
    if not animation.writers.is_available("ffmpeg"):
        assert main(["movie", str(run_dir), "--format", "mp4"]) == 2
        assert "ffmpeg" in capsys.readouterr().err


def _pid_into(path):
    import os

    path.write_text(str(os.getpid()))


def _fails(path):
    raise RuntimeError(f"no movie in {path}")


def test_the_movie_is_made_beside_the_figures_and_is_the_same_file(run_dir, tmp_path):
    """`fvcell run` makes the movie in a forked process while it draws the PNG figures
    (`output.beside`): the file is byte for byte what `write_movie` makes here afterwards."""
    import os

    assert (run_dir / "movie.gif").read_bytes() == movie.write_movie(run_dir, out=tmp_path / "here.gif").read_bytes()
    assert output.can_fork() == ((os.cpu_count() or 1) > 1)   # Linux: fork whenever there is a second core
    pid = tmp_path / "pid"
    with output.beside(_pid_into, pid):
        pass
    assert pid.exists() and int(pid.read_text()) != os.getpid()   # the job ran in another process


def test_beside_raises_the_jobs_error_and_runs_it_here_without_a_fork_or_when_it_fails(tmp_path, monkeypatch):
    import os

    with pytest.raises(RuntimeError, match="no movie in"):
        with output.beside(_fails, tmp_path):
            pass
    from concurrent.futures import ProcessPoolExecutor

    def no_fork(*args, **kwargs):
        raise DeprecationWarning("This process is multi-threaded, use of fork() may lead to deadlocks")

    for where, what, instead in ((output, "can_fork", lambda: False), (ProcessPoolExecutor, "submit", no_fork)):
        with monkeypatch.context() as m:
            m.setattr(where, what, instead)
            pid = tmp_path / f"pid_{what}"
            with output.beside(_pid_into, pid):
                assert not pid.exists()          # after the block, not before
            assert int(pid.read_text()) == os.getpid()
