// SPDX-License-Identifier: BSD-3-Clause
// Shared nanobind array types for the bindings.
#pragma once

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/pair.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>

#include <cstdint>

namespace nb = nanobind;
using namespace nb::literals;

template <typename T, typename... Shape>
using CArr = nb::ndarray<const T, nb::c_contig, nb::device::cpu, Shape...>;
template <typename T, typename... Shape>
using MArr = nb::ndarray<T, nb::c_contig, nb::device::cpu, Shape...>;
