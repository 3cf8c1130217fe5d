"""The estimation's remarks: one sentence per thing the operator should know, shared by the CLI and the window."""

from core.estimation.remarks import remarks
from core.estimation.specular import MIN_LOBE_SHARE


def test_remarks_name_what_the_summary_holds():
    s = {"counts": {"unseen_shadows": 512}, "texture_noise": {"relative": 0.052, "lobe_share": 0.234}}
    r = remarks(s)
    assert list(r) == ["unseen_shadows", "texture_noise"]
    assert r["unseen_shadows"].startswith("left out 512 observation(s) in shadows")
    assert r["texture_noise"] == ("the textures are noisy (5.2 % per observation): a specular lobe must reach "
                                  "23 % of the diffuse value to count")


def test_no_remark_where_nothing_needs_saying():
    assert remarks({"counts": {"unseen_shadows": 0}, "texture_noise": {"relative": 0.001,
                                                                       "lobe_share": MIN_LOBE_SHARE}}) == {}
    assert remarks({}) == {}
