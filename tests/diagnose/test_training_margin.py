"""The selection rule's training margin (``selection.MIN_TRAIN_GAIN_PCT``): a set must
lower the training rms too, not only the held-out rms and the BIC. The BIC counts every
sample as independent; between a truth that is not the model and the model the
residuals are correlated over many samples, so a change of the training fit too small
to mean anything still passes its margin. The real rig model on the tuning set's
recording that showed it (the acquired-truth plant, an LH_pist current recorded 12.5 %
high)."""

from __future__ import annotations

import pytest

from diagnosis import fit, selection
from diagnosis.inputs import with_inputs
from hil.rigmodel.evalset import TUNING
from hil.rigmodel.model import load_rig_model

GAIN, OFFSET = "input_gain:i_lh_pist", "input_offset:i_lh_pist"


@pytest.mark.slow
def test_an_offset_that_only_pulls_the_true_gain_is_not_named_beside_it() -> None:
    """The pair gain + offset pays on held-out data and on the BIC against the gain alone
    (the held-out part is far more sensitive to the gain than the training part, and the
    offset pulls the gain); its training rms is lower by less than the margin, so the gain
    alone is named."""
    entry = next(e for e in TUNING if e.name.startswith("LH_pist current 10 % high"))
    model = load_rig_model()
    rec = entry.recording(model)
    prob = fit.make_problem(with_inputs(model, rec), rec)
    sel = selection.select(prob, candidates=[GAIN, OFFSET], max_effects=2)
    assert sel.chosen.ids == (GAIN,)
    alone = next(f for f in sel.singles if f.ids == (GAIN,))
    pair = next(f for f in sel.combos if f.ids == (GAIN, OFFSET))
    # without the training margin the pair would pay against the gain alone
    assert pair.resolved
    assert 100.0 * (1.0 - pair.heldout_rms / alone.heldout_rms) >= selection.MIN_GAIN_PCT
    assert pair.bic <= alone.bic - selection.MIN_BIC_DROP
    assert 100.0 * (1.0 - pair.train_rms / alone.train_rms) < selection.MIN_TRAIN_GAIN_PCT
    assert not selection.pays(pair, alone)
    # the gain alone is far above the margin against the nominal model
    assert selection.pays(alone, sel.nominal)
