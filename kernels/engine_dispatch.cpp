// The one translation unit that instantiates every kernel variant (Engine::select_step).
#define HOPPERFLOW_ENGINE_DISPATCH
#include "engine.hpp"
