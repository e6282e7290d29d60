"""Predictor models: LC-LSTM (maneuvers), A-LSTM (accelerations), CS-LSTM (baseline), by CLI name."""
from predictor.models.a_lstm import ALSTM, ALSTMConfig
from predictor.models.cs_lstm import CSLSTM, CSConfig
from predictor.models.lc_lstm import LCLSTM, LCConfig

MODELS = {cls.name: cls for cls in (LCLSTM, ALSTM, CSLSTM)}

__all__ = ["MODELS", "ALSTM", "ALSTMConfig", "CSLSTM", "CSConfig", "LCLSTM", "LCConfig"]
