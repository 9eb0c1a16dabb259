"""ament_python build of the ik_service package, with its compiled search and closed form."""

from glob import glob
import importlib.util
import os
import sys

from setuptools import Extension, find_packages, setup

package_name = 'ik_service'
SEARCH_SOURCES = [os.path.join('src', 'compiled_search.cpp'),
                  os.path.join('src', 'compiled_search_bindings.cpp')]
SEARCH_HEADERS = [os.path.join('src', 'compiled_search.hpp')]


def cmeel_prefix():
    """
    Return the cmeel prefix of the pin wheel (include/, lib/), or exit with the reason.

    The compiled loop builds against the headers and libraries of the installed `pin`,
    `cmeel-eigen` and `cmeel-boost` wheels; without them the build fails here, loudly.
    """
    spec = importlib.util.find_spec('pinocchio')
    if spec is None or spec.origin is None:
        sys.exit('ik_service: the pin wheel (pinocchio) is not installed in this Python '
                 f'({sys.executable}); install requirements.txt first')
    # <prefix>/lib/python3.X/site-packages/pinocchio/__init__.py
    prefix = os.path.abspath(os.path.join(os.path.dirname(spec.origin), *[os.pardir] * 4))
    needed = [os.path.join(prefix, 'include', 'pinocchio', 'multibody.hpp'),
              os.path.join(prefix, 'include', 'eigen3', 'Eigen', 'Core'),
              os.path.join(prefix, 'include', 'boost', 'python.hpp'),
              os.path.join(prefix, 'lib', 'libpinocchio_default.so')]
    missing = [path for path in needed if not os.path.exists(path)]
    if missing:
        sys.exit('ik_service: cannot build the compiled loop, missing: ' + ', '.join(missing)
                 + ' (install pin and cmeel-eigen from requirements.txt)')
    return prefix


def search_extension():
    """Return the Extension of ik_service.solvers._compiled (src/compiled_search*.cpp)."""
    prefix = cmeel_prefix()
    library_dir = os.path.join(prefix, 'lib')
    boost_python = 'boost_python%d%d' % sys.version_info[:2]
    return Extension(
        'ik_service.solvers._compiled',
        sources=SEARCH_SOURCES,
        depends=SEARCH_HEADERS,
        include_dirs=[os.path.join(prefix, 'include'), os.path.join(prefix, 'include', 'eigen3')],
        # The compile definitions of Pinocchio's CMake config (pinocchio_headers and
        # pinocchio_default targets): the copied model must have the wheel's layout.
        define_macros=[('BOOST_MPL_LIMIT_LIST_SIZE', '30'),
                       ('BOOST_MPL_LIMIT_VECTOR_SIZE', '30'),
                       ('BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS', None),
                       ('BOOST_FUSION_INVOKE_MAX_ARITY', '12'),
                       ('PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION', None),
                       ('NDEBUG', None)],
        library_dirs=[library_dir],
        runtime_library_dirs=[library_dir],
        libraries=['pinocchio_default', boost_python],
        extra_compile_args=['-std=c++17', '-O3', '-Wno-deprecated-declarations'],
        language='c++',
    )


def analytic_extension():
    """Return the Extension of ik_service.analytic._compiled (plain CPython API, no deps)."""
    return Extension('ik_service.analytic._compiled',
                     sources=[os.path.join('src', 'analytic_compiled.cpp')],
                     extra_compile_args=['-std=c++17', '-O3'], language='c++')


setup(
    name=package_name,
    version='0.1.0',
    # ik_testing is the support code of test/ and benchmark/: never installed
    packages=find_packages(exclude=['test', 'test.*', 'ik_testing', 'ik_testing.*']),
    ext_modules=[search_extension(), analytic_extension()],
    data_files=[
        ('share/ament_index/resource_index/packages',
            ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='ik_service developers',
    maintainer_email='ik_service@example.com',
    description='Inverse kinematics as a ROS 2 service (Pinocchio + numpy).',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'ik_node = ik_service.ros.node:main',
            'ik_lifecycle_node = ik_service.ros.managed:main',
            'ik_client = ik_service.ros.client:main',
        ],
    },
)
