"""Action recognition: HMMs over skeleton streams (3.3.1) fused with object evidence (3.3.2)."""

from learning.actions.bayes import ActionPriors, ActionRecognizer
from learning.actions.hmm import HMMClassifier
from learning.actions.spotting import Segment

__all__ = ["ActionPriors", "ActionRecognizer", "HMMClassifier", "Segment"]
