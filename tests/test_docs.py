"""The documentation site builds with warnings as errors, offline, and says what the code does.

One ``sphinx-build -W`` of ``docs/`` (about 20-40 s) serves every test here: the generated API
pages reach every public name, the scenario and study key tables list every field of their
dataclasses, the CLI page every option of every subcommand, and the figures it quotes come
from the files in ``docs/data``. The README stays short and links only to pages that exist.
"""

import dataclasses
import html
import importlib
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
sys.path.insert(0, str(DOCS / "_ext"))

pytest.importorskip("sphinx")
pytest.importorskip("myst_parser")
pytest.importorskip("furo")

import hsmm_docs  # noqa: E402  (docs/_ext)


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    out = tmp_path_factory.mktemp("site")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
               MPLBACKEND="Agg", HSMM_DRAKE_DOCS_SOURCE=str(ROOT),
               # no network: a proxy that refuses everything, should anything try
               http_proxy="http://127.0.0.1:9", https_proxy="http://127.0.0.1:9", no_proxy="")
    result = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-E", "-q", "-b", "html",
                             str(DOCS), str(out / "html"), "-d", str(out / "doctrees")],
                            capture_output=True, text=True, env=env, cwd=ROOT, timeout=300)
    assert result.returncode == 0, f"sphinx-build -W failed:\n{result.stderr[-6000:]}"
    return out / "html"


def page(site, name) -> str:
    return (site / name).read_text()


def text_of(markup: str) -> str:
    text = html.unescape(re.sub(r"<[^>]+>", "", markup))
    return text.translate(str.maketrans({"\u2019": "'", "\u2018": "'", "\u201c": '"', "\u201d": '"', "\u2026": "..."}))


def test_site_builds_with_every_section(site):
    for name in ("index.html", "getting-started.html", "guides/weightings.html", "guides/stability.html",
                 "guides/learning.html", "guides/station.html", "guides/robot-tasks.html", "guides/live.html",
                 "guides/study.html", "guides/study-results.html", "guides/reliability.html", "figures.html",
                 "api/index.html", "reference/scenario.html", "reference/study.html", "reference/cli.html",
                 "measured.html"):
        assert (site / name).is_file(), name


def test_api_reaches_every_public_name(site):
    """Each public module has a page, and each of its public names is documented on it, or on the
    page of the module that defines it, with a link from the re-exporting module's page."""
    ids = {}
    for module in hsmm_docs.public_modules():
        markup = page(site, f"api/{module}.html")
        ids[module] = set(re.findall(r'id="([^"]+)"', markup))
    missing = []
    for module in hsmm_docs.public_modules():
        mod = importlib.import_module(module)
        for name in hsmm_docs.public_names(mod):
            value = getattr(mod, name)
            home = getattr(value, "__module__", module) if not isinstance(value, type(mod)) else None
            if home is None:
                continue
            if f"{module}.{name}" in ids[module]:
                continue
            real = hsmm_docs.defining_name(f"{module}.{name}")
            real_module = real.rsplit(".", 1)[0] if real else None
            if real and real_module in ids and real in ids[real_module]:
                continue
            missing.append(f"{module}.{name}")
    assert not missing, f"public names without documentation: {missing}"
    skill = page(site, "api/hsmm_drake.skill.html")
    for method in ("fit", "rollout", "weighting", "policy", "with_goal", "save", "load"):
        assert f'id="hsmm_drake.skill.Skill.{method}"' in skill, method


def test_re_exported_names_resolve_to_their_definition():
    assert hsmm_docs.defining_name("hsmm_drake.Skill") == "hsmm_drake.skill.Skill"
    assert hsmm_docs.defining_name("hsmm_drake.learning.GaussianHSMM") == "hsmm_drake.learning.hsmm.GaussianHSMM"
    assert hsmm_docs.defining_name("hsmm_drake.Skill.fit") == "hsmm_drake.skill.Skill.fit"
    # the new user's report: estimate_time_weight lives in learning.time_weight, not learning
    assert hsmm_docs.defining_name("hsmm_drake.learning.estimate_time_weight") is None
    assert hsmm_docs.defining_name("hsmm_drake.learning.time_weight.estimate_time_weight") == \
        "hsmm_drake.learning.time_weight.estimate_time_weight"


def _documented_names(text: str) -> set[str]:
    return set(re.findall(r"\bhsmm_drake(?:\.[A-Za-z_]\w*)+", text))


def test_every_dotted_name_the_docs_and_readme_write_exists():
    """A reader who copies ``hsmm_drake.x.y`` from a page can import it."""
    texts = [(p, p.read_text()) for p in [ROOT / "README.md", *DOCS.rglob("*.md")] if "_build" not in p.parts]
    bad = []
    for path, text in texts:
        for name in _documented_names(text):
            name = name.rstrip(".")
            if name.endswith((".py", ".json", ".yaml", ".npz")) or "/" in name:
                continue
            if hsmm_docs.defining_name(name) is None:
                bad.append(f"{path.relative_to(ROOT)}: {name}")
    assert not bad, bad


def test_scenario_and_study_key_tables_list_every_field(site):
    scenario = text_of(page(site, "reference/scenario.html"))
    from hsmm_drake.scenes.melody import MelodyConfig
    from hsmm_drake.scenes.railway_task import RailwayConfig
    from hsmm_drake.scenes.s_shape import SShapeConfig
    from hsmm_drake.scenes.station import GraspConfig, WamScenario
    from hsmm_drake.systems.controller import CompliantControllerConfig
    from hsmm_drake.systems.perturbation import PerturbationConfig

    for cls in (WamScenario, GraspConfig, CompliantControllerConfig, PerturbationConfig, MelodyConfig,
                RailwayConfig, SShapeConfig):
        rows, missing = hsmm_docs.dataclass_rows(cls)
        assert not missing, f"{cls.__name__}: fields without a meaning: {missing}"
        for key, _, default, meaning in rows:
            assert key in scenario, f"{cls.__name__}.{key}"
            assert " ".join(meaning.split()[:3]).replace("``", "") in scenario.replace("``", ""), \
                f"{cls.__name__}.{key}: meaning not shown"
    study = text_of(page(site, "reference/study.html"))
    from hsmm_drake.perturbations import KINDS
    from hsmm_drake.study.spec import LASA_FIELDS, TOP_LEVEL, WEIGHTING_OPTIONS, Settings

    for f in dataclasses.fields(Settings):
        assert f.name in study, f"settings.{f.name}"
    for key in TOP_LEVEL + LASA_FIELDS:
        assert f"{key}" in study, key
    for name, options in WEIGHTING_OPTIONS.items():
        assert name in study and all(o in study for o in options), name
    for kind, cls in KINDS.items():
        assert f"kind: {kind}" in study, kind
        for f in dataclasses.fields(cls):
            assert f.name in study, f"{kind}.{f.name}"


def test_key_table_reads_meanings_from_docstrings_and_comments():
    @dataclasses.dataclass
    class Example:
        a: int = 1
        """The a."""
        b: str = "x"    # the b,
                        # over two lines
        c: list = dataclasses.field(default_factory=lambda: [1, 2])

    rows, missing = hsmm_docs.dataclass_rows(Example)
    assert rows[0] == ("a", "int", "1", "The a.")
    assert rows[1] == ("b", "str", '"x"', "the b, over two lines")
    assert rows[2][2] == "[1, 2]" and missing == ["c"]


def test_cli_page_lists_every_option_of_every_subcommand(site):
    cli = text_of(page(site, "reference/cli.html"))
    parsers = hsmm_docs.subcommand_parsers()
    assert {"s-shape", "melody", "railway", "fit", "reproduce", "live", "study", "report"} <= set(parsers)
    for name, parser in parsers.items():
        assert f"hsmm-drake {name}" in cli, name
        for action in parser._actions:
            if "--help" in action.option_strings:
                continue
            for option in action.option_strings:
                assert option in cli, f"{name} {option}"
    assert "timespace:time=L" in cli            # the -w help names the knob


def test_figures_come_from_the_data_files(site):
    """Quoted figures are the values of the files in docs/data, formatted as the page asks."""
    metrics = json.loads((DOCS / "data" / "s_shape_metrics.json").read_text())
    weightings = text_of(page(site, "guides/weightings.html"))
    for form in ("occupancy", "paper"):
        for name in ("hsmm", "thsmm"):
            assert f"{metrics['hsmm_form_rmse_normal'][form][name]:.2f} mm" in weightings
    lag = metrics["per_state_knob"]["runs"]["profile"]["late"]["timing_lag"]
    assert f"{lag:.2f}" in weightings
    sources = hsmm_docs.load_sources()
    for key, source in sources.items():
        assert (DOCS / "data" / source["file"]).is_file(), key
        assert source["command"], key
    with pytest.raises(ValueError, match="no key 'nonexistent'"):
        hsmm_docs.measured_value("s_shape:mechanisms.nonexistent:.2f")
    with pytest.raises(ValueError, match="unknown source"):
        hsmm_docs.measured_value("nowhere:a.b")
    assert hsmm_docs.measured_value("lasa:shapes[shape=Sshape].shape")[0] == "Sshape"


def test_no_figure_is_typed_in_the_guides():
    """Numbers with a unit of measurement (mm, s, x real time, %) in the guides come through the
    measured role; what remains are settings (the paper's 1.1 s hold, 2 ms, 30 N ...) that the
    pages state as inputs. Each allowed literal is listed, so a typed result shows up here."""
    settings = {"1.1 s", "2 ms", "20 ms", "30 N", "5000 N/m", "40 N s/m", "0.25 s", "1 cm", "1.0-1.2 s",
                "60 %", "80 %", "5 %", "25 %", "10 %", "1e-4 m²", "3/s", "1e-3/s", "0.6 m",
                "20 s", "5 x", "95 %", "1 %", "0.01 s", "3 s"}   # (3 s: the learning target)
    unit = re.compile(r"(?<![\w.`-])\d+(?:\.\d+)?(?:-\d+(?:\.\d+)?)?(?: ?(?:mm|ms|s|%|N/m|N s/m|N|m²|x|/s|cm|m))(?![\w/])")
    typed = []
    for path in sorted((DOCS / "guides").glob("*.md")) + [DOCS / "getting-started.md", DOCS / "figures.md"]:
        text = path.read_text()
        text = re.sub(r"\{measured\}`[^`]+`", "", text)
        text = re.sub(r"```.*?```", "", text, flags=re.S)          # commands and code
        text = re.sub(r"`[^`]*`", "", text)                          # inline code: commands, options
        for m in unit.finditer(text):
            if m.group(0) not in settings:
                typed.append(f"{path.name}: {m.group(0)!r}")
    assert not typed, typed


def test_readme_is_short_and_its_links_exist():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 200
    links = re.findall(r"\]\(((?:docs|studies)/[^)#]+)", text)
    assert links, "the README links into the site"
    for link in links:
        assert (ROOT / link).is_file(), link
    assert "python -m sphinx -W" in text                 # how to build the site locally
    example = hsmm_docs.readme_example()
    assert '"timespace"' in example                      # the example shows the knob, not eq. (6)
