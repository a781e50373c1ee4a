"""The run-type registry (issue 20, item 1): one object per run type, one dispatch.

Every request field is read by some run type (or is common to all), every run type refuses an
option it does not read with one line naming the option and the run type, and the refusal
comes before any work (the library is not even opened).
"""

from __future__ import annotations

from dataclasses import fields

import pytest

from bipedcli.errors import InputError
from bipedcli.simulate.run_types import (
    COMMON,
    RUN_TYPES,
    check_reads,
    readers_of,
    run_type_of,
    template_request,
)
from bipedcli.simulate.runs import RunRequest
from bipedcli.simulate.template import TemplateRequest


def test_every_request_field_has_a_run_type_that_reads_it():
    unread = [f.name for f in fields(RunRequest) if f.name not in COMMON and not readers_of(f.name)]
    assert unread == []


def test_request_selects_its_run_type():
    assert run_type_of(RunRequest("g")).name == "phase"
    for name in ("ffpd", "task-fl", "vslipsl", "vs-ba"):
        assert run_type_of(RunRequest("g", controller=name)).name == name
    assert run_type_of(RunRequest("g", model="slipsl")).name == "template"
    assert run_type_of(TemplateRequest("g")).name == "template"
    with pytest.raises(InputError, match="--controller 'pid' unknown; allowed: ffpd, phase"):
        run_type_of(RunRequest("g", controller="pid"))


def test_template_request_keeps_what_a_template_reads():
    req = RunRequest("slipsl-A", model="vslipsl", pushes=("2:2.1:50:0",), duration=3.0,
                     steps=4, rtol=1e-9)
    tr = template_request(req)
    assert isinstance(tr, TemplateRequest)
    assert (tr.gait, tr.model, tr.pushes, tr.duration, tr.steps, tr.rtol) == \
        ("slipsl-A", "vslipsl", ("2:2.1:50:0",), 3.0, 4, 1e-9)


#: For each run type: (command-line arguments selecting it, an option it does not read).
IGNORED = {
    "ffpd": (("--controller", "ffpd"), ("--velocity-ref", "consistent"), "--velocity-ref"),
    "phase": ((), ("--interpolation", "collocation"), "--interpolation"),
    "task-fl": (("--controller", "task-fl"), ("--terrain", "rough"), "--terrain"),
    "vslipsl": (("--controller", "vslipsl"), ("--ds-control", "fl"), "--ds-control"),
    "vs-ba": (("--controller", "vs-ba"), ("--torso-acc", "consistent"), "--torso-acc"),
    "template": (("--model", "slipsl"), ("--controller", "ffpd"), "--controller"),
}


def test_the_table_covers_every_run_type():
    assert set(IGNORED) == set(RUN_TYPES)


@pytest.mark.parametrize("name", sorted(IGNORED))
def test_an_ignored_option_is_an_error_naming_the_run_type(run_cli, tmp_path, name):
    select, option, flag = IGNORED[name]
    lib = tmp_path / "lib"
    res = run_cli("--library", str(lib), "simulate", "any-gait", *select, *option)
    assert res.exit_code == 2, res.output
    err = res.stderr.strip()
    assert err.count("\n") == 0 and "Traceback" not in err
    assert err.startswith(f"error: {flag}: only with ") and f"run type {name!r}" in err
    assert not lib.exists()  # refused before the library is opened


def test_check_reads_names_the_readers():
    with pytest.raises(InputError) as exc:
        check_reads(RunRequest("g", controller="phase", switch_blend=0.0))
    assert str(exc.value).startswith("--switch-blend: only with --controller vslipsl or vs-ba; "
                                     "run type 'phase'")
    with pytest.raises(InputError, match=r"^--push: only with --controller ffpd or phase or "
                                         r"vslipsl or vs-ba or --model slipsl\|vslipsl"):
        check_reads(RunRequest("g", controller="task-fl", pushes=("1:2:0:0",)))
    assert check_reads(RunRequest("g", controller="vs-ba", switch_blend=0.0)).name == "vs-ba"


#: ``simulate --help`` sections of one run type or a few -> those run types.
SECTION_RUN_TYPES = {
    "5-link walker (--controller ffpd | phase)": ("ffpd", "phase"),
    "Task-space tracking of SLIP-SL (--controller task-fl)": ("task-fl",),
    "Robot on VSLIP-SL (--controller vslipsl) and vs-ba": ("vslipsl", "vs-ba"),
    "Variable-stiffness springs (--controller vs-ba)": ("vs-ba",),
}
#: ``simulate`` parameters whose request field has another name.
PARAM_FIELDS = {"fall_rules": "limits", "fall_limit": "limits", "push": "pushes"}


def test_help_sections_of_a_run_type_list_only_options_it_reads():
    from bipedcli.cli.help_sections import SIMULATE_SECTIONS

    assert set(SECTION_RUN_TYPES) <= set(SIMULATE_SECTIONS)
    wrong = []
    for title, names in SECTION_RUN_TYPES.items():
        for param in SIMULATE_SECTIONS[title]:
            field = PARAM_FIELDS.get(param, param)
            readers = {rt.name for rt in readers_of(field)}
            if not readers & set(names):  # listed under run types that do not read it
                wrong.append((title, param, sorted(readers)))
    assert wrong == []
