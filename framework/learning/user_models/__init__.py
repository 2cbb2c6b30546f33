"""User models: predict the quality (bad / neutral / good) of the user's reaction to an action.

* :mod:`~framework.learning.user_models.base` - the :class:`UserModel` interface (scikit-learn estimator
  API), the :data:`USER_MODELS` registry and :func:`make_user_model`.
* :mod:`~framework.learning.user_models.paper` - the paper's models: ``dt``, ``rf``, ``adaboost``,
  ``lgbm``, ``knn``.
* :mod:`~framework.learning.user_models.baselines` - ``random`` and ``one_rule``.
* :mod:`~framework.learning.user_models.outliers` - outlier removal before training.
* :mod:`~framework.learning.user_models.files` - model files (:func:`save_model`, :func:`load_model`).

Third-party models register with ``@register_user_model`` in a module named by an
``adaptive_hri.user_models`` entry point (or imported with ``--actions MODULE``).
"""

from framework.learning.user_models import baselines as _baselines  # noqa: F401 - registers
from framework.learning.user_models import paper as _paper  # noqa: F401 - registers
from framework.learning.user_models.base import (
    USER_MODELS,
    UserModel,
    encode_labels,
    make_user_model,
    register_user_model,
)
from framework.learning.user_models.baselines import OneRuleModel, RandomModel
from framework.learning.user_models.files import LoadedModel, load_model, read_header, save_model
from framework.learning.user_models.outliers import OUTLIER_METHODS, remove_outliers
from framework.learning.user_models.paper import (
    AdaBoostModel,
    DecisionTreeModel,
    KNNModel,
    LightGBMModel,
    RandomForestModel,
)

__all__ = [
    "USER_MODELS",
    "UserModel",
    "make_user_model",
    "register_user_model",
    "encode_labels",
    "save_model",
    "load_model",
    "read_header",
    "LoadedModel",
    "OUTLIER_METHODS",
    "remove_outliers",
    "DecisionTreeModel",
    "RandomForestModel",
    "AdaBoostModel",
    "LightGBMModel",
    "KNNModel",
    "RandomModel",
    "OneRuleModel",
]
