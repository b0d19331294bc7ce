"""The C++ styles demcross compiles into LIGGGHTS (styles/liggghts/): package data of the wheel."""
