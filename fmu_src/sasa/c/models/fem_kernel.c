/* The plant's substep loop for the finite-element plant: stepper_kernel.c (shipped unchanged as
 * stepper_kernel.inc), the loop of the pythonfmu plant, with its sizes n = K and p at run time
 * (the number of modes is a parameter) and its step matrices stored by rows, as sasa.stepper
 * passes them: the same operations in the same order. */
#define sasa_plant_substeps sasa_fem_substeps
#include "stepper_kernel.inc"
