/* header_use.c, compiled as C++ (ArduPilot builds its SITL as C++). */
#include "header_use.c"
