"""The reference method's three-branch front network with action and state-quality heads."""

from us_train.policies.deng.configuration_deng import DengConfig
from us_train.policies.deng.modeling_deng import DengPolicy, NormStats

__all__ = ["DengConfig", "DengPolicy", "NormStats"]
