"""Wei & Hirzinger: rotation parameterisations, toy worlds, the stereo/laser cell, servoing."""
