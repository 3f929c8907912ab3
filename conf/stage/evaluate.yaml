name: evaluate
description: closed-loop LTV-MPC with the GP and with the true model
