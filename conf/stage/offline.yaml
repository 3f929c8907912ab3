name: offline
description: one- and H-step open-loop prediction errors of the GP, the affine and the nominal model on held-out logs
