name: ablations
description: results over seeds from the multiruns of conf/experiment/ -> reports/ablations/
