// The engine contract suite (engine_contract_test.cpp) for the dpa engine, in test_model: built only with
// the network, on a checkpoint of a small untrained network.
#define I2P_CONTRACT_DPA 1
// The suite's fixture lives in an anonymous namespace of the included file, which GCC flags when the file is
// included rather than compiled (-Wsubobject-linkage); here it is this translation unit's own.
#pragma GCC diagnostic ignored "-Wsubobject-linkage"
#include "engine_contract_test.cpp"
