// placeholder so the eval library has a translation unit until its sources land
namespace nsl::eval {}
