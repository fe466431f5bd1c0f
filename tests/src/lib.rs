//! An independent numeric Lagrangian, built only from the parsed spec (never from the symbolic
//! engine), against which the generated code is checked.
