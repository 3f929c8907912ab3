name: cluster
description: reduce the transitions to the training set
